"""No controller: the plant runs open loop at u0 (its command may still be saturated)."""

from __future__ import annotations

from typing import Literal

import numpy as np

from pidlab.core.controllers.base import Controller, ControllerSpec, Gains, saturation
from pidlab.core.plants.base import Plant

TYPE = "none"


class Spec(ControllerSpec):
    type: Literal["none"]


def build(plant: Plant, spec: Spec) -> Controller:
    p, q, n = plant.n_inputs, plant.n_outputs, plant.n_states
    return Controller(TYPE, Gains.zeros(p, q), np.zeros((p, n)), saturation(plant, spec))
