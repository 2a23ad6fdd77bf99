"""A regular wave: w_j(t) = a_j sin(2π f t + φ_j), one sine per input at one frequency."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pidlab.contract.types import InputVector, NonNegative
from pidlab.core.disturbances.base import Disturbance, DisturbanceSpec, pick
from pidlab.core.shapes import vector

TYPE = "wave"


class Spec(DisturbanceSpec):
    type: Literal["wave"]
    amplitude: InputVector | None = None
    frequency: NonNegative | None = None
    phase: InputVector | None = None


@dataclass(frozen=True)
class Wave(Disturbance):
    """Amplitude a (p,) in input units, frequency f in Hz, phase φ (p,) in rad."""

    amplitude: np.ndarray
    frequency: float
    phase: np.ndarray

    def samples(self, t: np.ndarray, p: int) -> np.ndarray:
        return self.amplitude * np.sin(2 * np.pi * self.frequency * t[:, None] + self.phase)

    def to_dict(self) -> dict[str, Any]:
        return {"type": TYPE, "amplitude": self.amplitude.tolist(), "frequency": self.frequency,
                "phase": self.phase.tolist()}


def build(spec: Spec, default: Spec | None, p: int) -> Wave:
    return Wave(
        amplitude=vector(pick(spec, default, "amplitude", 1.0), "amplitude", p, "one per input"),
        frequency=float(pick(spec, default, "frequency", 1.0)),
        phase=vector(pick(spec, default, "phase", 0.0), "phase", p, "one per input, rad"),
    )
