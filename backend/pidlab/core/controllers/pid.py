"""The matrix PID of eq. 22: u = u0 + K_P e + K_I e_I + K_D e_d, each gain (p, q)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field

from pidlab.contract.types import SignalMatrix
from pidlab.core.controllers.base import Controller, ControllerSpec, Gains, Saturation, saturation
from pidlab.core.plants.base import Plant
from pidlab.core.shapes import matrix

TYPE = "pid"


#: Where e_I starts summing: at control start (pidlab's default) or at t₀ (the paper's sum).
IntegralStart = Literal["control_start", "t0"]
#: What e_d differentiates: the error (the paper) or the measurement (−y; no derivative kick).
Derivative = Literal["error", "measurement"]
INTEGRAL_START_DOC = ("where the integral e_I starts summing: \"control_start\" (default: "
                      "e_I(t_on) = e(t_on) Δt) or \"t0\" (the paper's e_I = Σ_{k≤n} e(t_k) Δt "
                      "from the first sample, open-loop error included)")
DERIVATIVE_DOC = ("what e_d differentiates: \"error\" (default, the paper: (e(t_n) − "
                  "e(t_{n−1}))/Δt) or \"measurement\" (−(y(t_n) − y(t_{n−1}))/Δt: no kick when "
                  "the reference steps); the chosen e_d is in the law, the cost and the learning")


class Spec(ControllerSpec):
    type: Literal["pid"]
    Kp: SignalMatrix | None = None
    Ki: SignalMatrix | None = None
    Kd: SignalMatrix | None = None
    integral_start: IntegralStart | None = Field(default=None, description=INTEGRAL_START_DOC)
    derivative: Derivative | None = Field(default=None, description=DERIVATIVE_DOC)


@dataclass(frozen=True)
class Pid(Controller):
    """A PID: its law is its three gain matrices, run with its two conventions."""

    integral_start: str = "control_start"
    derivative: str = "error"

    @classmethod
    def of(cls, plant: Plant, gains: Gains, sat: Saturation | None = None, *,
           integral_start: str = "control_start", derivative: str = "error") -> Pid:
        return cls(TYPE, gains, np.zeros((plant.n_inputs, plant.n_states)), sat,
                   integral_start, derivative)

    def design(self) -> dict[str, Any]:
        out = self.gains.to_dict()
        if self.integral_start != "control_start":  # the defaults are left implicit
            out["integral_start"] = self.integral_start
        if self.derivative != "error":
            out["derivative"] = self.derivative
        return out


def build(plant: Plant, spec: Spec) -> Pid:
    """Kp, Ki, Kd from the spec; an omitted gain is zero."""
    shape = (plant.n_inputs, plant.n_outputs)

    def gain(value: list[list[float]] | None, name: str) -> np.ndarray:
        return np.zeros(shape) if value is None else matrix(value, name, shape)

    gains = Gains(gain(spec.Kp, "Kp"), gain(spec.Ki, "Ki"), gain(spec.Kd, "Kd"))
    return Pid.of(plant, gains, saturation(plant, spec),
                  integral_start=spec.integral_start or "control_start",
                  derivative=spec.derivative or "error")
