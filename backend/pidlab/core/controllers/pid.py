"""The matrix PID of eq. 22: u = u0 + K_P e + K_I e_I + K_D e_d, each gain (p, q)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pidlab.contract.types import SignalMatrix
from pidlab.core.controllers.base import Controller, ControllerSpec, Gains, Saturation, saturation
from pidlab.core.plants.base import Plant
from pidlab.core.shapes import matrix

TYPE = "pid"


class Spec(ControllerSpec):
    type: Literal["pid"]
    Kp: SignalMatrix | None = None
    Ki: SignalMatrix | None = None
    Kd: SignalMatrix | None = None


@dataclass(frozen=True)
class Pid(Controller):
    """A PID: its law is its three gain matrices."""

    @classmethod
    def of(cls, plant: Plant, gains: Gains, sat: Saturation | None = None) -> Pid:
        return cls(TYPE, gains, np.zeros((plant.n_inputs, plant.n_states)), sat)

    def design(self) -> dict[str, Any]:
        return self.gains.to_dict()


def build(plant: Plant, spec: Spec) -> Pid:
    """Kp, Ki, Kd from the spec; an omitted gain is zero."""
    shape = (plant.n_inputs, plant.n_outputs)

    def gain(value: list[list[float]] | None, name: str) -> np.ndarray:
        return np.zeros(shape) if value is None else matrix(value, name, shape)

    gains = Gains(gain(spec.Kp, "Kp"), gain(spec.Ki, "Ki"), gain(spec.Kd, "Kd"))
    return Pid.of(plant, gains, saturation(plant, spec))
