"""Scenarios: duration, control start, operating point, reference, disturbances, noise."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from pidlab.contract.limits import MAX_SAMPLES
from pidlab.contract.messages import validate
from pidlab.contract.requests import ScenarioSpec
from pidlab.core import disturbances
from pidlab.core.disturbances import Disturbance, output
from pidlab.core.errors import ParameterError, PidlabError
from pidlab.core.plants.base import Plant
from pidlab.core.shapes import vector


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
    #: The output-disturbance path y_d = G_d w_d (``core.disturbances.output``), or None.
    output_disturbance: output.OutputDisturbance | None = None

    @property
    def n_samples(self) -> int:
        return int(round(self.duration / self.dt)) + 1

    @property
    def k_on(self) -> int:
        """Index of the first sample at which the controller acts."""
        return math.ceil(self.control_start / self.dt - 1e-9)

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
        if self.output_disturbance is not None:  # y = Hx + y_d + noise: added where noise is
            noise = noise + self.output_disturbance.samples(t)
        return ref, np.ascontiguousarray(dist, dtype=float), noise

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "duration": self.duration,
            "control_start": self.control_start,
            "x0": self.x0.tolist(),
            "u0": self.u0.tolist(),
            "reference": self.reference.tolist(),
            "disturbance": self.disturbance.to_dict(),
            "noise_std": self.noise_std.tolist(),
            "seed": self.seed,
        }
        if self.output_disturbance is not None:
            doc["output_disturbance"] = self.output_disturbance.to_dict()
        return doc


def make_scenario(plant: Plant, spec: ScenarioSpec | dict[str, Any] | None) -> Scenario:
    """Build a :class:`Scenario` from a request's ``scenario`` object and the plant's defaults.

    ``spec`` is a validated model, or a dict validated here.

    Raises
    ------
    PidlabError
        With ``loc`` relative to the scenario object (callers prefix ``"scenario"``).
    """
    given = validate(ScenarioSpec, spec or {})
    base = validate(ScenarioSpec, plant.defaults()["scenario"])

    def pick(name: str) -> Any:
        value = getattr(given, name)
        return getattr(base, name) if value is None else value

    n, p, q = plant.n_states, plant.n_inputs, plant.n_outputs
    dt = plant.dt
    unit = plant.time_unit or "s"
    duration = float(pick("duration"))
    if duration / dt + 1 > MAX_SAMPLES:
        raise ParameterError(
            f"duration is too long: at most {MAX_SAMPLES} samples of {dt} {unit} "
            f"({(MAX_SAMPLES - 1) * dt:g} {unit}) per episode",
            ("duration",),
        )
    control_start = float(pick("control_start"))
    if control_start >= duration:
        raise ParameterError(
            f"control_start must be between 0 and the duration ({duration:g} {unit})", ("control_start",)
        )
    return Scenario(
        duration=duration,
        control_start=control_start,
        x0=vector(pick("x0"), "x0", n, "one per state"),
        u0=vector(pick("u0"), "u0", p, "one per input"),
        reference=vector(pick("reference"), "reference", q, "one per output"),
        disturbance=disturbances.build(pick("disturbance"), base.disturbance or _NONE, p),
        noise_std=vector(pick("noise_std"), "noise_std", q, "one per output"),
        seed=int(pick("seed")),
        dt=dt,
        output_disturbance=_output_path(given, base, q, dt, int(round(duration / dt)) + 1),
    )


def _output_path(given: ScenarioSpec, base: ScenarioSpec, q: int, dt: float, n_samples: int
                 ) -> output.OutputDisturbance | None:
    """The scenario's output disturbance (the plant's default fills the gaps), or None."""
    default = base.output_disturbance
    spec = given.output_disturbance if given.output_disturbance is not None else default
    if spec is None:
        return None
    try:
        return output.build(spec, default, q, dt, n_samples)
    except PidlabError as err:
        raise err.at("output_disturbance") from None


_NONE = disturbances.SPEC.validate_python({"type": "none"})
