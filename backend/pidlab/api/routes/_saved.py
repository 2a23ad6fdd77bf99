"""What ``probes.py`` and ``simulations.py`` share: running a job, saving, listing, deleting."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from starlette.concurrency import run_in_threadpool
from starlette.responses import Response

from pidlab.api.deps import CoreRunner
from pidlab.api.present import iso, owner_names
from pidlab.api.problems import Forbidden, NotFound
from pidlab.api.responses import JSONResponse, RawJSONResponse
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
