"""Jacobian experiments (eq. 32): one-sample input pulses from a settled operating point."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pidlab.core.controllers import make_controller
from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import Plant, as_vector
from pidlab.core.scenario import Disturbance, Scenario, _number
from pidlab.core.simulate import simulate

PROBE_METHODS = ("one-step", "least-squares")
MAX_REPEATS = 50
#: Smallest probe step relative to the operating point: below it the plant's own drift
#: and rounding swamp the one-sample response.
MIN_STEP = 1e-6


@dataclass(frozen=True)
class ProbePlan:
    """A probe experiment.

    Input j is pulsed by ``delta_u[j]`` for one sample at t = settle_time + m·spacing,
    m = r·p + j for repeat r (repeats alternate the pulse sign, so slow drift cancels in
    the least-squares estimate).
    """

    u0: np.ndarray
    delta_u: np.ndarray
    settle_time: float
    spacing: float
    method: str = "one-step"
    repeats: int = 1
    noise_std: np.ndarray | None = None
    seed: int = 0


@dataclass
class ProbeResult:
    """Estimated Jacobian Ĵ (q, p) and the experiment behind it."""

    jacobian: np.ndarray
    y0: np.ndarray
    y_after: np.ndarray  # (p, q): y(t_j + dt) of the first pulse of each input
    true_jacobian: np.ndarray | None
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    pulse_times: np.ndarray

    @property
    def relative_error(self) -> float | None:
        """‖Ĵ − J‖_F / ‖J‖_F against the plant's exact one-step Jacobian."""
        if self.true_jacobian is None:
            return None
        return float(np.linalg.norm(self.jacobian - self.true_jacobian)
                     / np.linalg.norm(self.true_jacobian))

    def to_dict(self) -> dict[str, Any]:
        return {
            "jacobian": self.jacobian,
            "y0": self.y0,
            "y_after": self.y_after,
            "true_jacobian": self.true_jacobian,
            "relative_error": self.relative_error,
            "pulse_times": self.pulse_times,
            "trace": {"t": self.t, "u": self.u, "y": self.y},
        }


def make_plan(plant: Plant, spec: dict[str, Any]) -> ProbePlan:
    """Build a :class:`ProbePlan` from a probe request body and the plant's defaults."""
    d = plant.defaults()["probe"]
    p, q = plant.n_inputs, plant.n_outputs

    def get(name: str, fallback: Any) -> Any:
        value = spec.get(name)
        return fallback if value is None else value

    u0 = as_vector(get("u0", d["u0"]), "u0", p, "one per input")
    delta_u = as_vector(get("delta_u", d["delta_u"]), "delta_u", p, "one per input")
    if np.any(delta_u == 0):
        j = int(np.nonzero(delta_u == 0)[0][0])
        raise ParameterError(f"delta_u[{j}] is zero: every input needs a non-zero probe step",
                             ("delta_u", j))
    tiny = np.abs(delta_u) < MIN_STEP * np.maximum(1.0, np.abs(u0))
    if np.any(tiny):
        j = int(np.nonzero(tiny)[0][0])
        raise ParameterError(
            f"delta_u[{j}] is too small to measure: use at least {MIN_STEP:g} × max(1, |u0[{j}]|)",
            ("delta_u", j))
    settle_time = _number(get("settle_time", d["settle_time"]), "settle_time")
    spacing = _number(get("spacing", d["spacing"]), "spacing")
    if not np.isfinite(settle_time) or settle_time < 0:
        raise ParameterError("settle_time must be a non-negative number of seconds", ("settle_time",))
    if not np.isfinite(spacing) or spacing < 2 * plant.dt:
        raise ParameterError(f"spacing must be at least two samples ({2 * plant.dt:g} s)", ("spacing",))
    method = get("method", "one-step")
    if method not in PROBE_METHODS:
        raise ParameterError("method must be 'one-step' or 'least-squares'", ("method",))
    repeats = get("repeats", 1)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or not 1 <= repeats <= MAX_REPEATS:
        raise ParameterError(f"repeats must be an integer from 1 to {MAX_REPEATS}", ("repeats",))
    noise = spec.get("noise_std")
    noise_std = None if noise is None else as_vector(noise, "noise_std", q, "one per output")
    if noise_std is not None and np.any(noise_std < 0):
        raise ParameterError("noise_std must not be negative", ("noise_std",))
    seed = get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError("seed must be a non-negative integer", ("seed",))
    n_pulses = repeats * p
    duration = settle_time + n_pulses * spacing
    if duration / plant.dt > 100_000:
        raise ParameterError("the probe is too long: at most 100000 samples", ("spacing",))
    return ProbePlan(u0, delta_u, settle_time, spacing, method, repeats, noise_std, seed)


def run_probe(plant: Plant, plan: ProbePlan) -> ProbeResult:
    """Run the experiment open loop and estimate Ĵ (eq. 32, or least squares over repeats)."""
    p, q, dt = plant.n_inputs, plant.n_outputs, plant.dt
    n_pulses = plan.repeats * p
    pulse_times = plan.settle_time + plan.spacing * np.arange(n_pulses)
    duration = pulse_times[-1] + plan.spacing
    # The pulses are the input disturbance of an open-loop run.
    n_samples = int(round(duration / dt)) + 1
    pulses = np.zeros((n_samples, p))
    k_pulse = np.rint(pulse_times / dt).astype(int)
    signs = np.where((np.arange(n_pulses) // p) % 2 == 0, 1.0, -1.0)
    pulses[k_pulse, np.arange(n_pulses) % p] = signs * plan.delta_u[np.arange(n_pulses) % p]
    scenario = Scenario(
        duration=duration, control_start=duration, x0=plant.probe_initial_state(plan.u0),
        u0=plan.u0, reference=np.zeros(q), disturbance=Disturbance("sequence", sequence=pulses),
        noise_std=plan.noise_std if plan.noise_std is not None else np.zeros(q),
        seed=plan.seed, dt=dt,
    )
    traj = simulate(plant, scenario, make_controller(plant, {"type": "none"}))
    if traj.diverged:
        raise ParameterError(f"the probe experiment blew up: {traj.reason}; use smaller delta_u",
                             ("delta_u",))
    y = traj.y
    dy = y[k_pulse + 1] - y[k_pulse]  # (n_pulses, q)
    du = pulses[k_pulse]  # (n_pulses, p)
    # A response at the level of rounding error says nothing about the plant.
    floor = 1e-9 * max(1.0, float(np.abs(y).max()))
    for j in range(p):
        if np.abs(dy[j::p]).max() < floor:
            raise ParameterError(
                f"delta_u[{j}] is too small: the outputs' response to it is lost in rounding "
                "error (or input " f"{j} does not reach any output within one sample)",
                ("delta_u", j),
            )
    with np.errstate(all="ignore"):
        if plan.method == "one-step":
            jac = (dy[:p] / plan.delta_u[:, None]).T
        else:
            sol, *_ = np.linalg.lstsq(du, dy, rcond=None)  # dy ≈ du @ Jᵀ
            jac = sol.T
    true_j = plant.exact_jacobian(plan.u0)
    return ProbeResult(
        jacobian=np.asarray(jac, dtype=float), y0=y[k_pulse[0]], y_after=y[k_pulse[:p] + 1],
        true_jacobian=true_j, t=traj.t, u=traj.u, y=y, pulse_times=pulse_times,
    )
