"""Scenarios: duration, control start, operating point, reference, disturbances, noise."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from pidlab.core.errors import ParameterError, PidlabError
from pidlab.core.plants.base import Plant, as_vector

MAX_STEPS = 100_000
DISTURBANCE_TYPES = ("none", "wave", "step")


@dataclass(frozen=True)
class Disturbance:
    """An input disturbance w(t) added to u, sampled at each t_k and held over the sample."""

    type: str = "none"
    amplitude: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frequency: float = 0.0
    phase: np.ndarray = field(default_factory=lambda: np.zeros(0))
    time: float = 0.0
    #: type "sequence" (internal, e.g. probe pulses): the samples themselves, (N, p)
    sequence: np.ndarray | None = None

    def samples(self, t: np.ndarray, p: int) -> np.ndarray:
        """w(t_k) for every sample time: (N,) → (N, p)."""
        if self.type == "wave":
            return self.amplitude * np.sin(2 * np.pi * self.frequency * t[:, None] + self.phase)
        if self.type == "step":
            # A sample at the step time already sees the step (t_k >= time, with rounding slack).
            return np.where(t[:, None] >= self.time - 1e-9, self.amplitude, 0.0)
        if self.type == "sequence" and self.sequence is not None:
            return self.sequence
        return np.zeros((t.shape[0], p))

    def to_dict(self) -> dict[str, Any]:
        if self.type == "wave":
            return {"type": "wave", "amplitude": self.amplitude.tolist(),
                    "frequency": self.frequency, "phase": self.phase.tolist()}
        if self.type == "step":
            return {"type": "step", "time": self.time, "amplitude": self.amplitude.tolist()}
        return {"type": "none"}


@dataclass(frozen=True)
class Scenario:
    """One episode's conditions, already checked against a plant.

    Attributes
    ----------
    x0 : (n,) array, initial state
    u0 : (p,) array, operating-point input the controller output is added to
    reference : (q,) array, constant reference d
    noise_std : (q,) array, std of Gaussian measurement noise on y
    """

    duration: float
    control_start: float
    x0: np.ndarray
    u0: np.ndarray
    reference: np.ndarray
    disturbance: Disturbance
    noise_std: np.ndarray
    seed: int
    dt: float

    @property
    def n_samples(self) -> int:
        return int(round(self.duration / self.dt)) + 1

    @property
    def k_on(self) -> int:
        """Index of the first sample at which the controller acts."""
        return int(np.ceil(self.control_start / self.dt - 1e-9))

    def times(self) -> np.ndarray:
        return np.arange(self.n_samples) * self.dt

    def signals(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference (N, q), disturbance (N, p) and measurement noise (N, q) of one episode.

        The noise is drawn from ``numpy.random.default_rng(seed)``, so every episode of a
        session, and every run with the same seed, sees the same noise. Computed once per
        scenario (a session repeats it); the arrays are read-only by convention.
        """
        return self._signals

    @cached_property
    def _signals(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = self.times()
        q = self.reference.shape[0]
        ref = np.broadcast_to(self.reference, (t.shape[0], q)).copy()
        dist = self.disturbance.samples(t, self.u0.shape[0])
        if np.any(self.noise_std > 0):
            rng = np.random.default_rng(self.seed)
            noise = rng.standard_normal((t.shape[0], q)) * self.noise_std
        else:
            noise = np.zeros((t.shape[0], q))
        return ref, np.ascontiguousarray(dist, dtype=float), noise

    def to_dict(self) -> dict[str, Any]:
        return {
            "duration": self.duration,
            "control_start": self.control_start,
            "x0": self.x0.tolist(),
            "u0": self.u0.tolist(),
            "reference": self.reference.tolist(),
            "disturbance": self.disturbance.to_dict(),
            "noise_std": self.noise_std.tolist(),
            "seed": self.seed,
        }


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name} must be a number", (name,))
    out = float(value)
    if not np.isfinite(out):
        raise ParameterError(f"{name} must be a finite number", (name,))
    return out


def make_scenario(plant: Plant, spec: dict[str, Any] | None) -> Scenario:
    """Build a :class:`Scenario` from a request's ``scenario`` object and the plant's defaults.

    Raises
    ------
    PidlabError
        With ``loc`` relative to the scenario object (callers prefix ``"scenario"``).
    """
    spec = dict(spec or {})
    spec.pop("name", None)  # the label of a default scenario (e.g. "paper-wave"), informative only
    base = plant.defaults()["scenario"]
    unknown = set(spec) - set(base)
    if unknown:
        name = sorted(unknown)[0]
        raise ParameterError(f"unknown scenario field {name!r}", (name,))
    merged = {**base, **{k: v for k, v in spec.items() if v is not None}}
    n, p, q = plant.n_states, plant.n_inputs, plant.n_outputs
    dt = plant.dt
    duration = _number(merged["duration"], "duration")
    if duration <= 0:
        raise ParameterError("duration must be a positive number of seconds", ("duration",))
    if duration / dt + 1 > MAX_STEPS:
        raise ParameterError(
            f"duration is too long: at most {MAX_STEPS} samples of {dt} s "
            f"({(MAX_STEPS - 1) * dt:g} s) per episode",
            ("duration",),
        )
    control_start = _number(merged["control_start"], "control_start")
    if not 0 <= control_start < duration:
        raise ParameterError(
            f"control_start must be between 0 and the duration ({duration:g} s)", ("control_start",)
        )
    x0 = as_vector(merged["x0"], "x0", n, "one per state")
    u0 = as_vector(merged["u0"], "u0", p, "one per input")
    reference = as_vector(merged["reference"], "reference", q, "one per output")
    noise_std = as_vector(merged["noise_std"], "noise_std", q, "one per output")
    if np.any(noise_std < 0):
        raise ParameterError("noise_std must not be negative", ("noise_std",))
    seed = merged["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError("seed must be a non-negative integer", ("seed",))
    disturbance = _disturbance(merged["disturbance"], base["disturbance"], p)
    return Scenario(duration, control_start, x0, u0, reference, disturbance, noise_std, seed, dt)


def _disturbance(spec: Any, default: dict[str, Any], p: int) -> Disturbance:
    if not isinstance(spec, dict):
        raise ParameterError("disturbance must be an object with a 'type'", ("disturbance",))
    kind = spec.get("type", "none")
    if kind not in DISTURBANCE_TYPES:
        raise ParameterError(
            f"disturbance type must be one of {', '.join(DISTURBANCE_TYPES)}",
            ("disturbance", "type"),
        )
    if kind == "none":
        return Disturbance("none", np.zeros(p), 0.0, np.zeros(p))
    fallback = default if default.get("type") == kind else {}

    def field_(name: str, fill: Any) -> Any:
        return spec.get(name, fallback.get(name, fill))

    try:
        amplitude = as_vector(field_("amplitude", [1.0] * p), "amplitude", p, "one per input")
        if kind == "wave":
            frequency = _number(field_("frequency", 1.0), "frequency")
            if frequency < 0:
                raise ParameterError("frequency must not be negative (Hz)", ("frequency",))
            phase = as_vector(field_("phase", [0.0] * p), "phase", p, "one per input, rad")
            return Disturbance("wave", amplitude, frequency, phase)
        time = _number(field_("time", 0.0), "time")
        return Disturbance("step", amplitude, 0.0, np.zeros(p), time)
    except PidlabError as err:
        raise err.at("disturbance") from None
