"""No disturbance: w(t) = 0."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pidlab.core.disturbances.base import Disturbance, DisturbanceSpec

TYPE = "none"


class Spec(DisturbanceSpec):
    type: Literal["none"] = "none"


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    def samples(self, t: np.ndarray, p: int) -> np.ndarray:
        return np.zeros((t.shape[0], p))

    def to_dict(self) -> dict[str, Any]:
        return {"type": TYPE}


def build(spec: Spec, default: Spec | None, p: int) -> NoDisturbance:
    return NoDisturbance()
