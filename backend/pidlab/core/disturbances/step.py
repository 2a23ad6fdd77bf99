"""A step: w(t) = a for t ≥ time, 0 before."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pidlab.contract.types import FiniteFloat, InputVector
from pidlab.core.disturbances.base import Disturbance, DisturbanceSpec, pick
from pidlab.core.shapes import vector

TYPE = "step"


class Spec(DisturbanceSpec):
    type: Literal["step"]
    time: FiniteFloat | None = None
    amplitude: InputVector | None = None


@dataclass(frozen=True)
class Step(Disturbance):
    """Amplitude a (p,) in input units from ``time`` seconds on."""

    time: float
    amplitude: np.ndarray

    def samples(self, t: np.ndarray, p: int) -> np.ndarray:
        # A sample at the step time already sees the step (t_k >= time, with rounding slack).
        return np.where(t[:, None] >= self.time - 1e-9, self.amplitude, 0.0)

    def to_dict(self) -> dict[str, Any]:
        return {"type": TYPE, "time": self.time, "amplitude": self.amplitude.tolist()}


def build(spec: Spec, default: Spec | None, p: int) -> Step:
    return Step(
        time=float(pick(spec, default, "time", 0.0)),
        amplitude=vector(pick(spec, default, "amplitude", 1.0), "amplitude", p, "one per input"),
    )
