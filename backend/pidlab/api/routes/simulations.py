"""``/api/simulations``: one closed-loop run with metrics; saved simulations."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from starlette.responses import Response

from pidlab.api.deps import CoreDep, CredentialsDep, IdentityDep, StoreDep
from pidlab.api.routes import _saved
from pidlab.api.schemas import Problem, SavedItem, SimulationRequest, SimulationResult
from pidlab.core import jobs

router = APIRouter(prefix="/api/simulations", tags=["simulations"])

_NOT_FOUND: dict[int | str, dict[str, Any]] = {404: {"model": Problem}}


@router.post("", response_model=SimulationResult)
async def run_simulation(
    body: SimulationRequest,
    core: CoreDep,
    store: StoreDep,
    identity: IdentityDep,
    save: Annotated[bool, Query(description="keep the result; it then carries an id")] = False,
) -> Response:
    """Simulate one closed loop and measure it."""
    return await _saved.run(core, jobs.run_simulation, body, "simulation", store, identity, save)


@router.get("", response_model=list[SavedItem])
async def list_simulations(
    store: StoreDep,
    credentials: CredentialsDep,
    identity: IdentityDep,
    all: Annotated[bool, Query(description="everyone's, not only the caller's")] = False,
    limit: Annotated[int, Query(ge=1, le=_saved.MAX_LISTED)] = 200,
) -> Response:
    """Saved simulations, newest first."""
    return await _saved.listing("simulation", store, credentials, identity, all, limit)


@router.get("/{simulation_id}", response_model=SimulationResult, responses=_NOT_FOUND)
async def get_simulation(simulation_id: str, store: StoreDep) -> Response:
    """A saved simulation, as it was returned."""
    return await _saved.fetch("simulation", simulation_id, store)


@router.delete("/{simulation_id}", status_code=204, response_class=Response,
               responses={**_NOT_FOUND, 403: {"model": Problem}})
async def delete_simulation(simulation_id: str, store: StoreDep, identity: IdentityDep) -> Response:
    """Delete a saved simulation (its owner, or an instructor)."""
    return await _saved.delete("simulation", simulation_id, store, identity)
