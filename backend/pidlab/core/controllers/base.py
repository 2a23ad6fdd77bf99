"""What every controller type provides, and the one form the engine runs.

A type is one module of this package with

* ``TYPE``: the value of ``"type"`` in requests;
* ``Spec``: its contract model (a :class:`ControllerSpec`, so it takes the saturation fields);
* a frozen dataclass subclassing :class:`Controller` holding its law or design, whose
  ``to_dict`` adds the type's own fields;
* ``build(plant, spec)``: the controller from a validated spec, with the checks that need
  the plant (shapes, definiteness), errors located relative to the controller object.

and one line in the registry (:mod:`pidlab.core.controllers`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pidlab.contract.types import ContractModel, InputVector
from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import Plant
from pidlab.core.shapes import vector


@dataclass(frozen=True)
class Gains:
    """Matrix PID gains, each (p, q): u = K_P e + K_I e_I + K_D e_d."""

    Kp: np.ndarray
    Ki: np.ndarray
    Kd: np.ndarray

    @classmethod
    def zeros(cls, p: int, q: int) -> Gains:
        return cls(np.zeros((p, q)), np.zeros((p, q)), np.zeros((p, q)))

    def copy(self) -> Gains:
        return Gains(self.Kp.copy(), self.Ki.copy(), self.Kd.copy())

    def to_dict(self) -> dict[str, Any]:
        return {"Kp": self.Kp.tolist(), "Ki": self.Ki.tolist(), "Kd": self.Kd.tolist()}


@dataclass(frozen=True)
class Saturation:
    """Input limits on the controller's command (u0 + controller output), per input."""

    u_min: np.ndarray
    u_max: np.ndarray
    anti_windup: bool = True


@dataclass(frozen=True)
class Controller:
    """A controller in the one form the engine runs.

    u = u_base + K_P e + K_I e_I + K_D e_d − K_x (x − x_target), clipped to the saturation.
    A PID has K_x = 0 and u_base = u0; an LQR has zero PID gains, K_x = K and
    (x_target, u_base) the steady state that holds the reference; ``none`` is all zero.
    """

    type: str
    gains: Gains
    K: np.ndarray  # (p, n)
    saturation: Saturation | None = None

    def design(self) -> dict[str, Any]:
        """The type's own fields of :meth:`to_dict`."""
        return {}

    def for_scenario(self, plant: Plant, scenario: Any) -> Controller:
        """This controller for a scenario (a design that depends on the scenario's noise or
        operating point, like the LQG's, is redone; most types return themselves)."""
        return self

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": self.type, **self.design()}
        if self.saturation is not None:
            out["u_min"] = self.saturation.u_min.tolist()
            out["u_max"] = self.saturation.u_max.tolist()
            out["anti_windup"] = self.saturation.anti_windup
        return out


class ControllerSpec(ContractModel):
    """A controller object of a request; any type may saturate its command."""

    type: str
    u_min: InputVector | None = None
    u_max: InputVector | None = None
    anti_windup: bool | None = None


def saturation(plant: Plant, spec: ControllerSpec) -> Saturation | None:
    """The spec's input limits (None when it gives neither bound)."""
    if spec.u_min is None and spec.u_max is None:
        return None
    p = plant.n_inputs
    lo = vector(-1e300 if spec.u_min is None else spec.u_min, "u_min", p, "one per input")
    hi = vector(1e300 if spec.u_max is None else spec.u_max, "u_max", p, "one per input")
    if np.any(lo >= hi):
        j = int(np.nonzero(lo >= hi)[0][0])
        raise ParameterError(f"u_min must be below u_max for every input (not for input {j})",
                             ("u_min", j))
    return Saturation(lo, hi, True if spec.anti_windup is None else spec.anti_windup)
