"""The API's request and response models: the contract package, re-exported for the routes."""

from __future__ import annotations

from pidlab.contract.requests import (
    AccessRequest,
    ClassDeleteRequest,
    ConvergenceRequest,
    DescribeRequest,
    NameRequest,
    ProbeRequest,
    SessionPatch,
    SessionRequest,
    SimulationRequest,
)
from pidlab.contract.responses import (
    ClassDeleted,
    ClassStudent,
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
    "AccessRequest", "ClassDeleteRequest", "ClassDeleted", "ClassStudent", "Convergence",
    "ConvergenceRequest", "DescribeRequest", "Health", "Me", "NameRequest", "PlantDocument",
    "PlantSummary", "ProbeRequest", "ProbeResult", "Problem", "ResponseModel", "SavedItem",
    "SessionCreated", "SessionDocument", "SessionListItem", "SessionPatch", "SessionRequest",
    "SimulationRequest", "SimulationResult"
]
