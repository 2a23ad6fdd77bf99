"""Request and response models of ``POST /api/analysis``.

Its controller union is the registry's (none, pid, lqr with ``design``, lqi, lqg; the
contract's tagged unions register their tags, so the 422 renderer leaves them out of
locations).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pydantic import ConfigDict, Field

from pidlab.contract.plants import PlantSpec
from pidlab.contract.requests import ScenarioSpec
from pidlab.contract.responses import ResponseModel
from pidlab.contract.types import (
    ContractModel,
    tagged_union,
)
from pidlab.core.controllers import TYPES, ControllerSpec

#: Every controller type the registry has (the LQG included: the engine simulates it too).
_ANALYSED: dict[str, Any] = {kind: module.Spec for kind, module in TYPES.items()}


def _kind(value: Any) -> str | None:
    raw = value.get("type") if isinstance(value, dict) else getattr(value, "type", None)
    return f"{raw}-analysed" if isinstance(raw, str) and raw in _ANALYSED else None


if TYPE_CHECKING:
    AnalysedController = ControllerSpec
else:
    AnalysedController = tagged_union(
        {f"{k}-analysed": spec for k, spec in _ANALYSED.items()}, _kind,
        error_type="controller", message="type must be 'none', 'pid', 'lqr', 'lqi' or 'lqg'")

ANALYSIS_EXAMPLES: Any = [
    {"plant": "catamaran"},
    {"plant": "catamaran", "controller": {"type": "pid", "Kp": [[94.47, -128.88], [73.48, 164.43]],
                                          "Kd": [[9.01, -11.94], [7.01, 15.23]]}},
    {"plant": "catamaran", "controller": {"type": "lqr", "design": "discrete"}},
    {"plant": "quadruple-tank", "controller": {"type": "lqg"}},
]


class AnalysisRequest(ContractModel):
    """``POST /api/analysis``: the closed loop of a plant and a controller."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False,
                              json_schema_extra={"examples": ANALYSIS_EXAMPLES})

    plant: PlantSpec
    controller: AnalysedController | None = None
    scenario: ScenarioSpec | None = Field(
        default=None, description="operating point u0 (a nonlinear plant's linearisation) and "
        "noise_std (the LQG's default measurement covariance)")


class Analysis(ResponseModel):
    plant: dict[str, Any]
    controller: dict[str, Any]
    eigenvalues: list[dict[str, Any]]
    spectral_radius: float
    stable: bool
    tolerance: float
    verdict: str
    margins: dict[str, Any]
    step: dict[str, Any] | None
    sensitivity: dict[str, Any] | None
