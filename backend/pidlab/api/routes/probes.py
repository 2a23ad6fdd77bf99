"""``/api/probes``: the Jacobian experiment (eq. 32 or least squares); saved probes."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from starlette.responses import Response

from pidlab.api.deps import CoreDep, CredentialsDep, IdentityDep, StoreDep
from pidlab.api.routes import _saved
from pidlab.api.schemas import ProbeRequest, ProbeResult, Problem, SavedItem
from pidlab.core import jobs

router = APIRouter(prefix="/api/probes", tags=["probes"])

_NOT_FOUND: dict[int | str, dict[str, Any]] = {404: {"model": Problem}}


@router.post("", response_model=ProbeResult)
async def run_probe(
    body: ProbeRequest,
    core: CoreDep,
    store: StoreDep,
    identity: IdentityDep,
    save: Annotated[bool, Query(description="keep the result; it then carries an id")] = False,
) -> Response:
    """Run the Jacobian experiment: input j pulsed at settle_time + j·spacing."""
    return await _saved.run(core, jobs.run_probe, body, "probe", store, identity, save)


@router.get("", response_model=list[SavedItem])
async def list_probes(
    store: StoreDep,
    credentials: CredentialsDep,
    identity: IdentityDep,
    all: Annotated[bool, Query(description="everyone's, not only the caller's")] = False,
    limit: Annotated[int, Query(ge=1, le=_saved.MAX_LISTED)] = 200,
) -> Response:
    """Saved probes, newest first."""
    return await _saved.listing("probe", store, credentials, identity, all, limit)


@router.get("/{probe_id}", response_model=ProbeResult, responses=_NOT_FOUND)
async def get_probe(probe_id: str, store: StoreDep) -> Response:
    """A saved probe, as it was returned."""
    return await _saved.fetch("probe", probe_id, store)


@router.delete("/{probe_id}", status_code=204, response_class=Response,
               responses={**_NOT_FOUND, 403: {"model": Problem}})
async def delete_probe(probe_id: str, store: StoreDep, identity: IdentityDep) -> Response:
    """Delete a saved probe (its owner, or an instructor)."""
    return await _saved.delete("probe", probe_id, store, identity)
