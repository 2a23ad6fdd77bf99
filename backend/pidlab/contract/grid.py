"""Request bodies of the grid jobs: ``POST /api/sweeps`` and ``POST /api/robustness``.

The API validates with these models and so does the core (``core.sweep.plan``,
``core.robustness.plan``) when ``pidlab run`` hands it a spec file, so a mistake gets the
same located message either way. What depends on the plant (does a path lead to a number,
does the plant publish a parameter, is a controller's K the right shape) is the core's
check on top, located in the same body.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field

from pidlab.contract.limits import (
    MAX_DELAY_UNCERTAINTY,
    MAX_ID,
    MAX_PARAMS,
    MAX_ROBUSTNESS_CONTROLLERS,
    MAX_ROBUSTNESS_SAMPLES,
    MAX_ROBUSTNESS_SCENARIOS,
    MAX_SIGMA,
    MAX_SWEEP_AXES,
)
from pidlab.contract.plants import PlantSpec
from pidlab.contract.requests import ScenarioSpec
from pidlab.contract.types import ContractModel, Seed

#: A relative standard deviation: 0.1 is ±10 % (one σ).
Sigma = Annotated[float, Field(strict=False, allow_inf_nan=False, ge=0, le=MAX_SIGMA)]


class SweepRequest(ContractModel):
    """A session body and the axes to vary in it (``POST /api/sweeps``).

    The axes are checked by the core against the filled-in session (``core.sweep``): a
    path must lead to a number of the session body, an axis is one of ``values``,
    ``logspace [lo, hi, n]`` or ``linspace [lo, hi, n]``.
    """

    # No schema example on purpose: a fuzzer sending a valid example would start real jobs.
    # E.g. {"base": {"plant": "catamaran"}, "axes": [{"path": "eta", "logspace": [0.1, 3, 10]},
    #       {"path": "weights.W_P.1", "logspace": [100, 50000, 10]}]}
    kind: Literal["sweep"] | None = None
    base: dict[str, Any] = Field(description="a POST /api/sessions body")
    axes: list[dict[str, Any]] = Field(
        max_length=MAX_SWEEP_AXES,
        description='each {"path": "eta" | "weights.W_P.1" | ..., and one of "values": [...], '
                    '"logspace": [lo, hi, n], "linspace": [lo, hi, n]}')
    seed: Seed | None = None


class Uncertainty(ContractModel):
    """What varies between Monte Carlo samples; every field left out does not vary."""

    A: Sigma | None = Field(default=None, description="relative σ of every entry of the "
                            "linear model's A (entry × (1 + σ ε), ε standard normal)")
    B: Sigma | None = Field(default=None, description="relative σ of every entry of B")
    delay: Annotated[int, Field(strict=True, ge=0, le=MAX_DELAY_UNCERTAINTY)] | None = Field(
        default=None, description="± whole samples of input delay, drawn uniformly: a plant "
        "without dead time gets 0..delay extra samples on every input, a transfer-function "
        "plant with dead time ±delay on every element (never below zero); linear plants")
    params: Annotated[dict[Annotated[str, Field(min_length=1, max_length=MAX_ID)], Sigma],
                      Field(max_length=MAX_PARAMS)] | None = Field(
        default=None, description="relative σ of named physical parameters the plant "
        "publishes (GET /api/plants: uncertain_parameters), e.g. the quadruple tank's "
        "{\"k1\": 0.05, \"gamma1\": 0.02}")


class RobustnessRequest(ContractModel):
    """Fixed controllers on randomly perturbed copies of a plant (``POST /api/robustness``)."""

    # E.g. {"plant": "catamaran", "controllers": [{"name": "LQR", "type": "lqr"}],
    #       "uncertainty": {"A": 0.1, "B": 0.1, "delay": 1}, "samples": 200, "seed": 0}
    kind: Literal["robustness"] | None = None
    plant: PlantSpec
    controllers: list[dict[str, Any]] = Field(
        min_length=1, max_length=MAX_ROBUSTNESS_CONTROLLERS,
        description="controller objects (POST /api/simulations), each with an optional name")
    uncertainty: Uncertainty | None = None
    scenarios: list[ScenarioSpec | None] | None = Field(
        default=None, min_length=1, max_length=MAX_ROBUSTNESS_SCENARIOS,
        description="scenario objects; null is the plant's default")
    samples: Annotated[int, Field(strict=True, ge=1, le=MAX_ROBUSTNESS_SAMPLES)] = 100
    seed: Seed | None = None


__all__ = ["RobustnessRequest", "Sigma", "SweepRequest", "Uncertainty"]
