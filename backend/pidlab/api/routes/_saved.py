"""What ``probes.py`` and ``simulations.py`` share: running a job, saving, listing, deleting.

``saved_router`` builds the four routes of such a collection (run, list, get, delete).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query
from pydantic import BaseModel
from starlette.concurrency import run_in_threadpool
from starlette.responses import Response

from pidlab.api.deps import CoreDep, CoreRunner, CredentialsDep, IdentityDep, StoreDep
from pidlab.api.present import iso, owner_names
from pidlab.api.problems import Forbidden, NotFound
from pidlab.api.responses import JSONResponse, RawJSONResponse
from pidlab.api.schemas import Problem, SavedItem
from pidlab.contract.plants import plant_label
from pidlab.contract.requests import ProbeRequest, SimulationRequest
from pidlab.core import catalog
from pidlab.encoding import dumps
from pidlab.service.identity import Credentials, Identity
from pidlab.service.store import ResultKind, Store, new_id

MAX_LISTED = 1000


def _plant_names() -> dict[str, str]:
    return {p["id"]: p["name"] for p in catalog.list_plants()}


def _run_and_encode(
    job: Callable[[Any], dict[str, Any]],
    body: ProbeRequest | SimulationRequest,
    kind: ResultKind,
    store: Store,
    identity: Identity,
    save: bool,
) -> bytes:
    result = job(body)
    if not save:
        return dumps(result)
    result_id = new_id()
    saved = {**result, "id": result_id}
    store.results.save(kind, result_id, owner=identity.id, plant=plant_label(body.plant),
                      created_at=time.time(), result=saved)
    return dumps(saved)


async def run(
    core: CoreRunner,
    job: Callable[[Any], dict[str, Any]],
    body: ProbeRequest | SimulationRequest,
    kind: ResultKind,
    store: Store,
    identity: Identity,
    save: bool,
) -> Response:
    """Run a core job off the event loop (encoding included) and optionally keep its result."""
    encoded = await core(_run_and_encode, job, body, kind, store, identity, save)
    return RawJSONResponse(encoded)


def _listing(kind: ResultKind, store: Store, credentials: Credentials, identity: Identity,
             everyone: bool, limit: int) -> list[dict[str, Any]]:
    items = store.results.recent(kind, owner=None if everyone else identity.id, limit=limit)
    names = owner_names(store, credentials, [i.owner for i in items])
    plants = _plant_names()
    return [
        {
            "id": i.id,
            "plant": str(i.plant),
            "plant_name": plants.get(str(i.plant), "Custom state-space model"),
            "created_at": iso(i.created_at),
            "owner": names[i.owner],
            "mine": i.owner == identity.id,
        }
        for i in items
    ]


async def listing(kind: ResultKind, store: Store, credentials: Credentials, identity: Identity,
                  everyone: bool, limit: int) -> Response:
    """Saved results, newest first: the caller's, or everyone's."""
    items = await run_in_threadpool(_listing, kind, store, credentials, identity, everyone, limit)
    return JSONResponse(items)


async def fetch(kind: ResultKind, result_id: str, store: Store) -> Response:
    """One saved result exactly as it was returned, or 404."""
    found = await run_in_threadpool(store.results.get, kind, result_id)
    if found is None:
        raise NotFound(f"no saved {kind} with this id")
    return RawJSONResponse(found[1].encode())


def _delete(store: Store, kind: ResultKind, result_id: str) -> None:
    store.results.delete(kind, result_id)
    store.db.reclaim()  # give the freed pages back to the file system


async def delete(kind: ResultKind, result_id: str, store: Store, identity: Identity) -> Response:
    """Delete a saved result: its owner or an instructor only."""
    owner = await run_in_threadpool(store.results.owner, kind, result_id)
    if owner is None:
        raise NotFound(f"no saved {kind} with this id")
    if owner != identity.id and not identity.instructor:
        raise Forbidden(f"only the person who saved this {kind} may delete it")
    await run_in_threadpool(_delete, store, kind, result_id)
    return Response(status_code=204)


@dataclass(frozen=True)
class Collection:
    """One kind of saved result as the API serves it (``/api/probes``, ``/api/simulations``)."""

    kind: ResultKind  # "probe": also the path parameter ``probe_id`` and the route names
    plural: str  # "probes": the path and the tag
    job: Callable[[Any], dict[str, Any]]
    request: type[BaseModel]
    result: type[BaseModel]
    run_doc: str  # the POST route's description


def saved_router(c: Collection) -> APIRouter:
    """``POST``/``GET`` ``/api/<plural>`` and ``GET``/``DELETE`` ``/api/<plural>/{<kind>_id}``."""
    router = APIRouter(prefix=f"/api/{c.plural}", tags=[c.plural])
    not_found: dict[int | str, dict[str, Any]] = {404: {"model": Problem}}
    id_name = f"{c.kind}_id"
    item_id = Annotated[str, Path(alias=id_name)]

    async def run_job(
        body: Any,
        core: CoreDep,
        store: StoreDep,
        identity: IdentityDep,
        save: Annotated[bool, Query(description="keep the result; it then carries an id")] = False,
    ) -> Response:
        return await run(core, c.job, body, c.kind, store, identity, save)

    async def list_saved(
        store: StoreDep,
        credentials: CredentialsDep,
        identity: IdentityDep,
        all: Annotated[bool, Query(description="everyone's, not only the caller's")] = False,
        limit: Annotated[int, Query(ge=1, le=MAX_LISTED)] = 200,
    ) -> Response:
        return await listing(c.kind, store, credentials, identity, all, limit)

    async def get_saved(result_id: str, store: StoreDep) -> Response:
        return await fetch(c.kind, result_id, store)

    async def delete_saved(result_id: str, store: StoreDep, identity: IdentityDep) -> Response:
        return await delete(c.kind, result_id, store, identity)

    # FastAPI reads the body's model and the path parameter's name from the signature.
    run_job.__annotations__["body"] = c.request
    get_saved.__annotations__["result_id"] = item_id
    delete_saved.__annotations__["result_id"] = item_id
    router.add_api_route("", run_job, methods=["POST"], response_model=c.result,
                         name=f"run_{c.kind}", description=c.run_doc)
    router.add_api_route("", list_saved, methods=["GET"], response_model=list[SavedItem],
                         name=f"list_{c.plural}",
                         description=f"Saved {c.plural}, newest first.")
    router.add_api_route(f"/{{{id_name}}}", get_saved, methods=["GET"],
                         response_model=c.result, responses=not_found,
                         name=f"get_{c.kind}",
                         description=f"A saved {c.kind}, as it was returned.")
    router.add_api_route(f"/{{{id_name}}}", delete_saved, methods=["DELETE"],
                         status_code=204, response_class=Response,
                         responses={**not_found, 403: {"model": Problem}},
                         name=f"delete_{c.kind}",
                         description=f"Delete a saved {c.kind} (its owner, or an instructor).")
    return router
