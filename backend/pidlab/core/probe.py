"""Jacobian experiments (eq. 32): one-sample input pulses from a settled operating point,
read one or h samples later (Ĵ_h); and the impulse-response experiment (``method:
"impulse"``): a seeded random binary sequence on every input at once, from which the first
L Markov parameters M_1…M_L are fitted by least squares."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pidlab.contract.limits import MAX_MARKOV, MAX_SAMPLES
from pidlab.contract.messages import validate
from pidlab.contract.requests import ProbeFields
from pidlab.core.controllers import make_controller
from pidlab.core.disturbances import Disturbance
from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import Plant
from pidlab.core.scenario import Scenario
from pidlab.core.shapes import vector
from pidlab.core.simulate import Trajectory, simulate

#: "auto" horizon: a response counts once it exceeds this many standard deviations of the
#: difference of two noisy samples (√2·σ for measurement noise σ).
NOISE_FLOOR_SIGMAS = 5.0

#: Smallest probe step relative to the operating point: below it the plant's own drift
#: and rounding swamp the one-sample response.
MIN_STEP = 1e-6

#: Default number of Markov parameters of the impulse probe (capped by its window).
DEFAULT_L = 50
#: The impulse probe's binary sequence comes from ``default_rng([seed, PRBS_STREAM])``, a
#: stream independent of the measurement noise's ``default_rng(seed)`` (the same stream
#: would correlate input and noise and bias the least squares).
PRBS_STREAM = 0x5EED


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
    #: Samples after the pulse at which the response is read (Ĵ_h): one h, a (q, p)
    #: matrix of them, or "auto".
    horizon: int | str | np.ndarray = 1
    #: Markov parameters the impulse method fits (None for the pulse methods).
    L: int | None = None


@dataclass
class ProbeResult:
    """Estimated Jacobian Ĵ (q, p) and the experiment behind it.

    ``horizon`` (q, p) is the sample h_ij after the pulse at which pair (i, j) was read:
    Ĵ_h[i, j] ≈ ∂y_i(t + h_ij Δt)/∂u_j(t), the h-th Markov parameter for a linear plant.
    """

    jacobian: np.ndarray
    y0: np.ndarray
    y_after: np.ndarray  # (p, q): y(t_j + dt) of the first pulse of each input
    true_jacobian: np.ndarray | None
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    pulse_times: np.ndarray
    horizon: np.ndarray | None = None
    #: The impulse method's M̂_1…M̂_L (L, q, p) and the model's H Φ^{j−1} Γ beside them.
    markov: np.ndarray | None = None
    true_markov: np.ndarray | None = None

    @property
    def relative_error(self) -> float | None:
        """‖Ĵ − J‖_F / ‖J‖_F against the plant's exact (horizon) Jacobian; for the impulse
        method the same over the whole stack M_1…M_L. None when the reference is zero."""
        est, ref = ((self.markov, self.true_markov) if self.markov is not None
                    else (self.jacobian, self.true_jacobian))
        if ref is None or est is None:
            return None
        scale = float(np.linalg.norm(ref))
        if scale == 0.0:
            return None
        return float(np.linalg.norm(est - ref) / scale)

    def to_dict(self) -> dict[str, Any]:
        return {
            "jacobian": self.jacobian,
            "y0": self.y0,
            "y_after": self.y_after,
            "true_jacobian": self.true_jacobian,
            "relative_error": self.relative_error,
            "pulse_times": self.pulse_times,
            "horizon": self.horizon,
            "trace": {"t": self.t, "u": self.u, "y": self.y},
            **({} if self.markov is None else {"L": int(self.markov.shape[0]),
                                                "markov": self.markov,
                                                "true_markov": self.true_markov}),
        }


@dataclass(frozen=True)
class Pulses(Disturbance):
    """The probe's input pulses as a disturbance: the samples themselves, (N, p)."""

    sequence: np.ndarray

    def samples(self, t: np.ndarray, p: int) -> np.ndarray:
        return self.sequence

    def to_dict(self) -> dict[str, Any]:
        return {"type": "pulses"}


def make_plan(plant: Plant, spec: ProbeFields | dict[str, Any] | None) -> ProbePlan:
    """Build a :class:`ProbePlan` from probe fields (a validated model, or a dict validated
    here) and the plant's defaults."""
    given = validate(ProbeFields, {} if spec is None else spec)
    d = plant.defaults()["probe"]
    p, q = plant.n_inputs, plant.n_outputs
    u0 = vector(d["u0"] if given.u0 is None else given.u0, "u0", p, "one per input")
    delta_u = vector(d["delta_u"] if given.delta_u is None else given.delta_u, "delta_u", p,
                     "one per input")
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
    settle_time = float(d["settle_time"] if given.settle_time is None else given.settle_time)
    spacing = float(d["spacing"] if given.spacing is None else given.spacing)
    if spacing < 2 * plant.dt:
        raise ParameterError(f"spacing must be at least two samples "
                             f"({2 * plant.dt:g} {plant.time_unit})", ("spacing",))
    repeats = given.repeats or 1
    noise_std = None if given.noise_std is None else vector(given.noise_std, "noise_std", q,
                                                            "one per output")
    duration = settle_time + repeats * p * spacing
    if duration / plant.dt > MAX_SAMPLES:
        raise ParameterError(f"the probe is too long: at most {MAX_SAMPLES} samples", ("spacing",))
    method = given.method or "one-step"
    window = int(round(spacing / plant.dt))
    L = None
    if method == "impulse":
        if given.horizon is not None:
            raise ParameterError("horizon is for the pulse probes; the impulse probe fits every "
                                 "sample up to L", ("horizon",))
        L = min(window, DEFAULT_L) if given.L is None else given.L
        if window < L:
            raise ParameterError(
                f"L = {L} is beyond the probe's window of {window} samples (spacing / dt): use "
                f"at most {window}, or a longer spacing (L may be at most {MAX_MARKOV})", ("L",))
        return ProbePlan(u0, delta_u, settle_time, spacing, method, repeats, noise_std,
                         given.seed or 0, 1, L)
    if given.L is not None:
        raise ParameterError("L is the number of Markov parameters of the impulse probe: set "
                             "method to 'impulse'", ("L",))
    raw = d.get("horizon", 1) if given.horizon is None else given.horizon
    horizon: int | str | np.ndarray = raw if not isinstance(raw, list) else np.asarray(raw, np.int64)
    if isinstance(horizon, np.ndarray) and horizon.shape != (q, p):
        raise ParameterError(f"horizon must be one number or a {q}×{p} matrix (outputs × "
                             "inputs)", ("horizon",))
    h_max = int(np.max(horizon)) if not isinstance(horizon, str) else 0
    if h_max > window:
        raise ParameterError(
            f"horizon {h_max} is beyond the probe's window of {window} samples (spacing / dt): "
            f"use at most {window}, or a longer spacing", ("horizon",))
    return ProbePlan(u0, delta_u, settle_time, spacing, method, repeats,
                     noise_std, given.seed or 0, horizon)


def markov_parameter(plant: Plant, u0: np.ndarray, h: int) -> np.ndarray:
    """H Φ^{h−1} Γ of the (linearised) discrete model, (q, p)."""
    phi, gamma = plant.discrete_model(u0)
    return np.asarray(plant.kernel_model().H @ np.linalg.matrix_power(phi, h - 1) @ gamma,
                      dtype=float)


def markov_parameters(plant: Plant, u0: np.ndarray, L: int) -> np.ndarray:
    """M_1…M_L = H Φ^{j−1} Γ of the (linearised) discrete model, (L, q, p)."""
    phi, gamma = plant.discrete_model(u0)
    h = plant.kernel_model().H
    out = np.empty((L, h.shape[0], gamma.shape[1]))
    g = np.asarray(gamma, dtype=float)
    for j in range(L):
        out[j] = h @ g
        g = phi @ g
    return out


#: "auto" horizon: samples before a pulse from which the previous pulses' tail's slope is
#: fitted, and the factor by which its linear change is allowed for (a decaying tail changes
#: by at most its current slope per sample; the factor covers tails of several modes).
TAIL_FIT = 10
TAIL_FACTOR = 2.0


def _auto_horizon(y: np.ndarray, k_pulse: np.ndarray, p: int, window: int, floor: np.ndarray
                  ) -> np.ndarray:
    """Per pair (i, j), the first sample m = 1..window after input j's first pulse at which
    output i departs from its pre-pulse value by more than ``floor[i]`` plus what the earlier
    pulses' tail can contribute by then, ``TAIL_FACTOR · m · |slope|`` (the slope fitted by
    least squares over the ``TAIL_FIT`` samples up to the pulse: the tail of a decaying
    response changes by at most its current slope per sample). A pair that never departs
    takes its input's earliest horizon (1 if no output of that input responds).

    A heuristic for the tail: exact for one decaying exponential, with a factor 2 margin
    for sums of them; an oscillating tail can still be read as a response."""
    q = y.shape[1]
    h = np.zeros((q, p), dtype=int)
    m = np.arange(1, window + 1)[:, None]
    for j in range(p):
        k = int(k_pulse[j])
        n = min(TAIL_FIT, k + 1)
        if n >= 2:
            s = np.arange(n) - (n - 1) / 2.0
            slope = np.abs(s @ y[k - n + 1:k + 1]) / float(s @ s)  # (q,)
        else:
            slope = np.zeros(q)
        dev = np.abs(y[k + 1:k + window + 1] - y[k])  # (window, q)
        limit = floor[None, :] + TAIL_FACTOR * m[:dev.shape[0]] * slope[None, :]
        for i in range(q):
            above = np.nonzero(dev[:, i] > limit[:, i])[0]
            h[i, j] = int(above[0]) + 1 if above.size else 0
        found = h[:, j][h[:, j] > 0]
        h[h[:, j] == 0, j] = int(found.min()) if found.size else 1
    return h


def _open_loop(plant: Plant, plan: ProbePlan, duration: float, inputs: np.ndarray) -> Trajectory:
    """The plant run open loop from the plan's operating point, ``inputs`` (N, p) added to u0."""
    q = plant.n_outputs
    scenario = Scenario(
        duration=duration, control_start=duration, x0=plant.probe_initial_state(plan.u0),
        u0=plan.u0, reference=np.zeros(q), disturbance=Pulses(inputs),
        noise_std=plan.noise_std if plan.noise_std is not None else np.zeros(q),
        seed=plan.seed, dt=plant.dt,
    )
    traj = simulate(plant, scenario, make_controller(plant, {"type": "none"}))
    if traj.diverged:
        raise ParameterError(f"the probe experiment blew up: {traj.reason}; use smaller delta_u",
                             ("delta_u",))
    return traj


def run_probe(plant: Plant, plan: ProbePlan) -> ProbeResult:
    """Run the experiment open loop and estimate Ĵ (eq. 32, or least squares over repeats),
    or the Markov parameters (``method: "impulse"``)."""
    if plan.method == "impulse":
        return _run_impulse(plant, plan)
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
    traj = _open_loop(plant, plan, duration, pulses)
    y = traj.y
    # A response at the level of rounding error says nothing about the plant.
    floor = 1e-9 * max(1.0, float(np.abs(y).max()))
    if not _multi(plan.horizon):
        hor = np.ones((q, p), dtype=int)
        dy = y[k_pulse + 1] - y[k_pulse]  # (n_pulses, q)
    else:
        if isinstance(plan.horizon, np.ndarray):
            hor = plan.horizon.astype(int)
        elif plan.horizon == "auto":
            noise = plan.noise_std if plan.noise_std is not None else np.zeros(q)
            hor = _auto_horizon(y, k_pulse, p, int(round(plan.spacing / dt)),
                                np.maximum(floor, NOISE_FLOOR_SIGMAS * np.sqrt(2.0) * noise))
        else:
            hor = np.full((q, p), int(plan.horizon))
        inp = np.arange(n_pulses) % p
        rows = k_pulse[:, None] + hor.T[inp]  # (n_pulses, q): where pair (i, input) is read
        dy = y[rows, np.arange(q)[None, :]] - y[k_pulse][:, :]
    du = pulses[k_pulse]  # (n_pulses, p)
    within = "within the horizon" if _multi(plan.horizon) else "within one sample"
    window = int(round(plan.spacing / dt))
    for j in range(p):
        if np.abs(dy[j::p]).max() < floor:
            k = int(k_pulse[j])
            later = np.abs(y[k + 1:k + window + 1] - y[k]).max(axis=0) > floor
            if later.any():
                lag = int(np.nonzero((np.abs(y[k + 1:k + window + 1] - y[k]) > floor)
                                     .any(axis=1))[0][0]) + 1
                raise ParameterError(
                    f"input {j} reaches no output {within}: it has a dead time (its first "
                    f"response is {lag} samples after the pulse), so this Jacobian is zero "
                    "and gives no gradient; use horizon \"auto\" (or a horizon of at least "
                    f"{lag}), or method \"impulse\"", ("horizon",))
            raise ParameterError(
                f"delta_u[{j}] is too small: the outputs' response to it is lost in rounding "
                "error (or input " f"{j} does not reach any output {within})",
                ("delta_u", j),
            )
    with np.errstate(all="ignore"):
        if plan.method == "one-step":
            jac = (dy[:p] / plan.delta_u[:, None]).T
        else:
            sol, *_ = np.linalg.lstsq(du, dy, rcond=None)  # dy ≈ du @ Jᵀ
            jac = sol.T
    if not _multi(plan.horizon):
        true_j = plant.exact_jacobian(plan.u0)
        y_after = y[k_pulse[:p] + 1]
    else:
        markov = {h: markov_parameter(plant, plan.u0, h) for h in np.unique(hor)}
        true_j = np.array([[markov[hor[i, j]][i, j] for j in range(p)] for i in range(q)])
        y_after = y[k_pulse[:p, None] + hor.T, np.arange(q)[None, :]]
    return ProbeResult(
        jacobian=np.asarray(jac, dtype=float), y0=y[k_pulse[0]], y_after=y_after,
        true_jacobian=true_j, t=traj.t, u=traj.u, y=y, pulse_times=pulse_times, horizon=hor,
    )


def _multi(horizon: int | str | np.ndarray) -> bool:
    """Whether a horizon reads anything but the one-step response."""
    return not (isinstance(horizon, (int, np.ndarray)) and np.all(np.asarray(horizon) == 1))


def impulse_regressors(du: np.ndarray, rows: np.ndarray, L: int) -> np.ndarray:
    """The least-squares regressors of the impulse probe: for each row k, [1, Δu(t_{k−1}), …,
    Δu(t_{k−L})] ((len(rows), 1 + p·L); Δu before the first sample is zero)."""
    p = du.shape[1]
    padded = np.vstack([np.zeros((L, p)), du])
    x = np.empty((rows.shape[0], 1 + p * L))
    x[:, 0] = 1.0
    for j in range(1, L + 1):
        x[:, 1 + (j - 1) * p:1 + j * p] = padded[L + rows - j]
    return x


def _run_impulse(plant: Plant, plan: ProbePlan) -> ProbeResult:
    """The impulse-response experiment and its least-squares fit.

    From the settled operating point u0 (after ``settle_time``), every input takes
    u0_j ± delta_u_j, the sign drawn per sample and input from a seeded generator, until
    the end (``repeats · p · spacing`` after settle_time, as the pulse probe). The fit is
    y(t_k) = c + Σ_{j=1..L} M_j (u(t_{k−j}) − u0) over k from the start of the sequence
    (c: the operating point's output), by least squares on the applied inputs.
    """
    p, q, dt = plant.n_inputs, plant.n_outputs, plant.dt
    L = int(plan.L or 1)
    duration = plan.settle_time + plan.repeats * p * plan.spacing
    n_samples = int(round(duration / dt)) + 1
    k_start = int(round(plan.settle_time / dt))
    rng = np.random.default_rng([plan.seed, PRBS_STREAM])
    excitation = np.zeros((n_samples, p))
    signs = rng.integers(0, 2, size=(n_samples - 1 - k_start, p)) * 2.0 - 1.0
    excitation[k_start:n_samples - 1] = signs * plan.delta_u
    traj = _open_loop(plant, plan, duration, excitation)
    y = traj.y
    rows = np.arange(k_start, n_samples)
    x = impulse_regressors(traj.u - plan.u0, rows, L)
    with np.errstate(all="ignore"):
        sol, _, rank, _ = np.linalg.lstsq(x, y[rows], rcond=None)
    if rank < x.shape[1] or not np.isfinite(sol).all():
        raise ParameterError(
            f"the experiment is too short to fit {L} Markov parameters of {p} inputs: use "
            "more repeats or a longer spacing", ("repeats",))
    markov = np.ascontiguousarray(sol[1:].reshape(L, p, q).transpose(0, 2, 1))
    floor = 1e-9 * max(1.0, float(np.abs(y).max()))
    for j in range(p):
        if np.abs(markov[:, :, j]).max() * abs(plan.delta_u[j]) < floor:
            raise ParameterError(
                f"delta_u[{j}] is too small: the outputs' response to it is lost in rounding "
                f"error (or input {j} does not reach any output within L = {L} samples)",
                ("delta_u", j))
    true_markov = markov_parameters(plant, plan.u0, L)
    y0 = sol[0]
    return ProbeResult(
        jacobian=markov[0].copy(), y0=y0, y_after=y0[None, :] + (markov[0] * plan.delta_u).T,
        true_jacobian=true_markov[0], t=traj.t, u=traj.u, y=y,
        pulse_times=np.array([k_start * dt]), horizon=None, markov=markov,
        true_markov=true_markov,
    )
