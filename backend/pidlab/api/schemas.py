"""The API's request and response models: the contract package, re-exported for the routes."""

from __future__ import annotations

from pidlab.contract.requests import (
    AccessRequest,
    ConvergenceRequest,
    DescribeRequest,
    NameRequest,
    ProbeRequest,
    SessionRequest,
    SimulationRequest,
)
from pidlab.contract.responses import (
    Convergence,
    Health,
    Me,
    PlantDocument,
    PlantSummary,
    ProbeResult,
    Problem,
    ResponseModel,
    SavedItem,
    SessionCreated,
    SessionDocument,
    SessionListItem,
    SimulationResult,
)

_Response = ResponseModel  # the base of a route's own response model

__all__ = [
    "AccessRequest", "Convergence", "ConvergenceRequest", "DescribeRequest", "Health", "Me",
    "NameRequest", "PlantDocument", "PlantSummary", "Problem", "ProbeRequest", "ProbeResult",
    "SavedItem", "SessionCreated", "SessionDocument", "SessionListItem", "SessionRequest",
    "SimulationRequest", "SimulationResult", "ResponseModel",
]
