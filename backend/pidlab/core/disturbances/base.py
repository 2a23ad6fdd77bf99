"""What every disturbance type provides: its contract model, its signal, its document.

A type is one module of this package with

* ``TYPE``: the value of ``"type"`` in requests;
* ``Spec``: its contract model (a :class:`DisturbanceSpec`; every field optional);
* a frozen dataclass subclassing :class:`Disturbance` (``samples``, ``to_dict``);
* ``build(spec, default, p)``: the dataclass from a validated spec, the plant's default
  disturbance when it has the same type (its fields fill the ones the spec leaves out),
  and the plant's number of inputs ``p``; errors located relative to the disturbance.

and one line in the registry (:mod:`pidlab.core.disturbances`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, TypeVar

import numpy as np

from pidlab.contract.types import ContractModel

T = TypeVar("T")


class DisturbanceSpec(ContractModel):
    """A disturbance object of a request: ``{"type": ..., ...}``."""

    type: str


class Disturbance(ABC):
    """An input disturbance w(t) added to u, sampled at each t_k and held over the sample."""

    @abstractmethod
    def samples(self, t: np.ndarray, p: int) -> np.ndarray:
        """w(t_k) for every sample time: (N,) → (N, p)."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The disturbance as a request would give it, every default filled in."""


def pick(spec: DisturbanceSpec, default: DisturbanceSpec | None, name: str, fill: T) -> T:
    """Field ``name`` of the spec, else of the plant's default of the same type, else ``fill``."""
    for source in (spec, default):
        value = getattr(source, name, None) if source is not None else None
        if value is not None:
            return value
    return fill
