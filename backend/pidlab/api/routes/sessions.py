"""``/api/sessions``: start, list, read, stop, delete and export learning sessions."""

from __future__ import annotations

import asyncio
import contextlib
import csv
import io
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request
from starlette.concurrency import run_in_threadpool
from starlette.responses import Response

from pidlab.api.deps import CoreDep, CredentialsDep, IdentityDep, ManagerDep
from pidlab.api.gzipped import MINIMUM_SIZE, HeadCache, accepts_gzip
from pidlab.api.present import iso, joined_tail, owner_names, service_fields, session_document
from pidlab.api.problems import Conflict, Forbidden, NotFound
from pidlab.api.responses import JSONResponse, RawJSONResponse, download
from pidlab.api.routes.access import clean_name
from pidlab.api.schemas import (
    Problem,
    SessionCreated,
    SessionDocument,
    SessionListItem,
    SessionPatch,
    SessionRequest,
)
from pidlab.contract.limits import MAX_READ_WAIT
from pidlab.core import jobs
from pidlab.core.status import SessionStatus
from pidlab.encoding import dumps
from pidlab.service.hub import Draining, StreamLimit
from pidlab.service.identity import Credentials, Identity
from pidlab.service.sessions import LiveSession, SessionManager, SessionView
from pidlab.service.settings import Settings
from pidlab.service.store import Store
from pidlab.service.store.sessions import SessionListing

router = APIRouter(prefix="/api/sessions", tags=["sessions"])

MAX_LISTED = 1000
_NOT_FOUND: dict[int | str, dict[str, Any]] = {404: {"model": Problem}}
_NO_SUCH = "no session with this id"

#: ``?wait=``: how long a request may wait for a queued or running session to end.
Wait = Annotated[float, Query(
    ge=0, le=MAX_READ_WAIT,
    description="seconds to wait for a queued or running session to end before answering; "
                "the answer comes as soon as it ends (0: at once)")]


def _owner(store: Store, credentials: Credentials, owner: str) -> str:
    return owner_names(store, credentials, [owner])[owner]


def private(request: Request) -> bool:
    """``PIDLAB_PRIVATE_SESSIONS``: students see only their own sessions."""
    settings: Settings = request.app.state.settings
    return settings.private_sessions


def hidden_from(identity: Identity, owner: str, private_sessions: bool) -> bool:
    """Is a session of ``owner`` invisible to ``identity``? (private sessions: not theirs)"""
    return private_sessions and owner != identity.id and not identity.instructor


@dataclass(frozen=True)
class _EndedDocument:
    """An ended session's document for one reader: the encoded core (the same for every
    reader of this ``version``), and the reader's ``tail`` that follows ``core[:-1]``."""

    version: tuple[str, float]  # (id, updated_at)
    core: bytes
    tail: bytes

    def body(self) -> bytes:
        return self.core[:-1] + self.tail


def _found(manager: SessionManager, credentials: Credentials, identity: Identity,
           session_id: str, private_sessions: bool = False) -> bytes | _EndedDocument | None:
    """The session document for ``identity``: encoded, or for an ended session in two
    parts; ``None``: no such session, or hidden from ``identity``.

    An ended session's core document comes encoded from the manager's cache; the fields
    that depend on who asks, or that change (the names), are added to it each time.
    """
    ended = manager.ended_document(session_id)
    if ended is not None:
        head, core = ended
        if hidden_from(identity, head.owner, private_sessions):
            return None
        fields = service_fields(head.owner, head.created_at, head.updated_at, None, identity,
                                _owner(manager.store, credentials, head.owner))
        fields["name"] = manager.store.sessions.name(session_id)
        return _EndedDocument((session_id, head.updated_at), core, joined_tail(core, fields))
    view = manager.view(session_id)
    if view is None or hidden_from(identity, view.owner, private_sessions):
        return None
    doc = session_document(view, identity, _owner(manager.store, credentials, view.owner))
    doc["name"] = manager.store.sessions.name(session_id)
    return dumps(doc)


def _document(manager: SessionManager, credentials: Credentials, identity: Identity,
              session_id: str, private_sessions: bool = False) -> bytes | None:
    """The encoded session document (``None``: no such session, or hidden from ``identity``)."""
    found = _found(manager, credentials, identity, session_id, private_sessions)
    return found.body() if isinstance(found, _EndedDocument) else found


#: Ended documents' compressed heads (:mod:`pidlab.api.gzipped`), by version.
_COMPRESSED = HeadCache()


def prepare_ended(session_id: str, updated_at: float, core: bytes) -> None:
    """Compress a just-ended session's document head for its first gzip reader
    (``SessionManager.on_document_kept``, on the session's worker): the owner's page, or a
    client waiting for the end (``?wait``), is on its way to read it, and the head is
    ready when the read gets there (interleaved servers, 30 catamaran sessions each, twice:
    ``POST ?wait`` 0.5 ms sooner and 0.06 ms later, a poll every 5 ms 0.4 and 0.3 ms
    sooner)."""
    if len(core) >= MINIMUM_SIZE:
        _COMPRESSED.get((session_id, updated_at), core[:-1])


def _document_response(manager: SessionManager, credentials: Credentials, identity: Identity,
                       session_id: str, private_sessions: bool, gzip: bool) -> Response | None:
    """:func:`_document` as a response; an ended one already gzipped when the reader takes
    gzip (its head compressed once for every reader; ``GZipMiddleware`` leaves it be)."""
    found = _found(manager, credentials, identity, session_id, private_sessions)
    if found is None:
        return None
    if not isinstance(found, _EndedDocument):
        return RawJSONResponse(found)
    if not gzip or len(found.core) < MINIMUM_SIZE:
        return RawJSONResponse(found.body())
    body = _COMPRESSED.get(found.version, found.core[:-1]).finish(found.tail)
    return RawJSONResponse(body, headers={"Content-Encoding": "gzip", "Vary": "Accept-Encoding"})


@router.post("", status_code=201, response_model=SessionCreated,
             responses={429: {"model": Problem, "description": "a session limit was reached"}})
async def create_session(
    body: SessionRequest,
    request: Request,
    manager: ManagerDep,
    identity: IdentityDep,
    core: CoreDep,
    credentials: CredentialsDep,
    wait: Wait = 0.0,
) -> Response:
    """Start a learning session; it is queued and runs in the background. With ``wait``,
    the answer is its document once it has ended (or when the wait runs out), as
    ``GET /api/sessions/{id}?wait=`` gives it; without, its id and status."""
    active = await core(_prepare_and_submit, manager, body, identity.id)
    if wait > 0:
        await _until_ended(request, manager, identity, active.id, wait)
        found = await run_in_threadpool(_document_response, manager, credentials, identity,
                                        active.id, private(request),
                                        accepts_gzip(request.headers))
        if found is None:  # deleted meanwhile
            return JSONResponse({"id": active.id, "status": SessionStatus.STOPPED.value},
                                status_code=201)
        found.status_code = 201
        return found
    # the status it was created with; a short session may have ended by now already
    return JSONResponse({"id": active.id, "status": SessionStatus.QUEUED.value}, status_code=201)


def _prepare_and_submit(manager: SessionManager, body: SessionRequest, owner: str
                        ) -> LiveSession:
    return manager.submit(jobs.prepare_session(body, sample_gains=True), owner=owner)


def _listing(manager: SessionManager, credentials: Credentials, identity: Identity,
             everyone: bool, limit: int) -> list[dict[str, Any]]:
    rows = manager.store.sessions.listing(owner=None if everyone else identity.id, limit=limit)
    return list_items(manager, credentials, identity, rows)


def list_items(manager: SessionManager, credentials: Credentials, identity: Identity,
               rows: list[SessionListing]) -> list[dict[str, Any]]:
    """``GET /api/sessions`` items of ``rows``, live sessions as they are now."""
    names = owner_names(manager.store, credentials, [r.owner for r in rows])
    items = []
    for r in rows:
        status, n_episodes, best_cost, updated = r.status, r.n_episodes, r.best_cost, r.updated_at
        live = manager.overlay(r.id) if not SessionStatus(status).terminal else None
        if live is not None:
            status, n_episodes, best_cost, updated = live
        plant = r.plant if isinstance(r.plant, dict) else {"id": str(r.plant)}
        items.append({
            "id": r.id,
            "status": status,
            "reason": r.reason,
            "plant": str(plant.get("id", "unknown")),
            "plant_name": str(plant.get("name", "")),
            "created_at": iso(r.created_at),
            "updated_at": iso(updated),
            "n_episodes": n_episodes,
            "best_cost": best_cost,
            "owner": names[r.owner],
            "mine": r.owner == identity.id,
            "name": r.name,
            "eta": r.eta,
            "weights": r.weights,
            "jacobian_source": r.jacobian_source,
            "gradient": r.gradient,
        })
    return items


@router.get("", response_model=list[SessionListItem], responses={403: {"model": Problem}})
async def list_sessions(
    request: Request,
    manager: ManagerDep,
    credentials: CredentialsDep,
    identity: IdentityDep,
    all: Annotated[bool, Query(description="everyone's sessions, not only the caller's")] = False,
    limit: Annotated[int, Query(ge=1, le=MAX_LISTED)] = 200,
) -> Response:
    """Saved sessions, newest first: the caller's, or with ``all=1`` everyone's."""
    if all and private(request) and not identity.instructor:
        raise Forbidden("sessions on this server are private: only an instructor may list "
                        "everyone's (leave out all=1 for your own)")
    items = await run_in_threadpool(_listing, manager, credentials, identity, all, limit)
    return JSONResponse(items)


@router.get("/{session_id}", response_model=SessionDocument, responses=_NOT_FOUND)
async def get_session(
    session_id: str,
    request: Request,
    manager: ManagerDep,
    credentials: CredentialsDep,
    identity: IdentityDep,
    wait: Wait = 0.0,
) -> Response:
    """The session document: episodes so far, best gains, convergence, comparison."""
    if wait > 0:
        await _until_ended(request, manager, identity, session_id, wait)
    found = await run_in_threadpool(_document_response, manager, credentials, identity,
                                    session_id, private(request), accepts_gzip(request.headers))
    if found is None:
        raise NotFound(_NO_SUCH)
    return found


async def _until_ended(request: Request, manager: SessionManager, identity: Identity,
                       session_id: str, seconds: float) -> None:
    """Wait, at most ``seconds``, for a live session to end: the ``wait`` of a read.

    The wait holds no thread, only the connection, and counts as one of the caller's open
    streams (and of its address's): past either limit, or for a session it may not see, it
    does not wait. It ends early when the server shuts down
    (:class:`~pidlab.service.hub.Draining`).
    """
    live = manager.active(session_id)
    if live is None or hidden_from(identity, live.owner, private(request)):
        return
    streams: StreamLimit = request.app.state.streams
    per_address: StreamLimit = request.app.state.address_streams
    if not streams.open(identity.id):
        return
    try:
        if not per_address.open(identity.address):
            return
        draining: Draining = request.app.state.draining
        watcher = live.hub.watch_end()
        draining.add(watcher.wakeup)
        try:
            with contextlib.suppress(asyncio.TimeoutError):  # not the builtin one before 3.11
                await asyncio.wait_for(watcher.wakeup.wait(), seconds)
        finally:
            draining.discard(watcher.wakeup)
            live.hub.unsubscribe(watcher)
            per_address.close(identity.address)
    finally:
        streams.close(identity.id)


@router.patch("/{session_id}", response_model=SessionDocument,
              responses={**_NOT_FOUND, 403: {"model": Problem}})
async def rename_session(session_id: str, body: SessionPatch, request: Request,
                         manager: ManagerDep, credentials: CredentialsDep,
                         identity: IdentityDep) -> Response:
    """Name a session (null or empty clears the name); its owner only."""
    owner = await run_in_threadpool(manager.store.sessions.owner, session_id)
    if owner is None or hidden_from(identity, owner, private(request)):
        raise NotFound(_NO_SUCH)
    if owner != identity.id:
        raise Forbidden("only the person who started this session may name it")
    await run_in_threadpool(manager.store.sessions.rename, session_id, clean_name(body.name))
    found = await run_in_threadpool(_document, manager, credentials, identity, session_id)
    if found is None:  # deleted meanwhile
        raise NotFound(_NO_SUCH)
    return RawJSONResponse(found)


@router.post("/{session_id}/stop", response_model=SessionDocument,
             responses={**_NOT_FOUND, 403: {"model": Problem}})
async def stop_session(session_id: str, manager: ManagerDep, credentials: CredentialsDep,
                       identity: IdentityDep) -> Response:
    """Stop a session between episodes (a queued one at once); its owner only."""
    view = await run_in_threadpool(manager.view, session_id)
    if view is None:
        raise NotFound(_NO_SUCH)
    if view.owner != identity.id:
        raise Forbidden("only the person who started this session may stop it")
    await run_in_threadpool(manager.stop, session_id)
    found = await run_in_threadpool(_document, manager, credentials, identity, session_id)
    if found is None:  # deleted meanwhile
        raise NotFound(_NO_SUCH)
    return RawJSONResponse(found)


@router.delete("/{session_id}", status_code=204, response_class=Response,
               responses={**_NOT_FOUND, 403: {"model": Problem}})
async def delete_session(session_id: str, manager: ManagerDep, identity: IdentityDep) -> Response:
    """Delete a session and its episodes (its owner, or an instructor)."""
    owner = await run_in_threadpool(manager.store.sessions.owner, session_id)
    if owner is None:
        raise NotFound(_NO_SUCH)
    if owner != identity.id and not identity.instructor:
        raise Forbidden("only the person who started this session (or an instructor) may "
                        "delete it")
    await run_in_threadpool(manager.delete, session_id)
    return Response(status_code=204)


def _gain_columns(episodes: list[dict[str, Any]]) -> list[tuple[str, int, int]]:
    if not episodes:
        return []
    gains = episodes[0]["gains"]
    return [(name, i, j) for name in ("Kp", "Ki", "Kd")
            for i, row in enumerate(gains[name]) for j in range(len(row))]


def episodes_csv(doc: dict[str, Any]) -> str:
    """One row per episode: index, cost, then every gain as ``Kp[i][j]``."""
    episodes = doc["episodes"]
    columns = _gain_columns(episodes)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["index", "cost", *(f"{n}[{i}][{j}]" for n, i, j in columns)])
    for ep in episodes:
        g = ep["gains"]
        writer.writerow([ep["index"], repr(float(ep["cost"])),
                         *(repr(float(g[n][i][j])) for n, i, j in columns)])
    return out.getvalue()


def trajectory_csv(trajectory: dict[str, Any], outputs: list[str], inputs: list[str]) -> str:
    """The full trajectory: ``t``, one ``y_<output>`` and one ``u_<input>`` column each."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["t", *(f"y_{name}" for name in outputs), *(f"u_{name}" for name in inputs)])
    for t, y, u in zip(trajectory["t"], trajectory["y"], trajectory["u"], strict=True):
        writer.writerow([repr(float(t)), *(repr(float(v)) for v in y),
                         *(repr(float(v)) for v in u)])
    return out.getvalue()


def _signal_names(view: SessionView, trajectory: dict[str, Any]) -> tuple[list[str], list[str]]:
    plant = view.plant
    outputs = list(plant.get("outputs") or [])
    inputs = list(plant.get("inputs") or [])
    q = len(trajectory["y"][0]) if trajectory["y"] else len(outputs)
    p = len(trajectory["u"][0]) if trajectory["u"] else len(inputs)
    if len(outputs) != q:
        outputs = [f"y{i + 1}" for i in range(q)]
    if len(inputs) != p:
        inputs = [f"u{i + 1}" for i in range(p)]
    return outputs, inputs


def _export(manager: SessionManager, credentials: Credentials, identity: Identity,
            session_id: str, fmt: str, what: str, private_sessions: bool = False) -> Response:
    view = manager.view(session_id)
    if view is None or hidden_from(identity, view.owner, private_sessions):
        raise NotFound(_NO_SUCH)
    stem = f"pidlab-session-{session_id[:8]}"
    if fmt == "json":
        doc = session_document(view, identity, _owner(manager.store, credentials, view.owner))
        doc["name"] = manager.store.sessions.name(session_id)
        return download(dumps(doc, indent=True), f"{stem}.json", "application/json")
    if what == "episodes":
        return download(episodes_csv(view.document), f"{stem}-episodes.csv",
                        "text/csv; charset=utf-8")
    trajectory = manager.store.sessions.best_trajectory(session_id)
    if trajectory is None:
        if not SessionStatus(view.status).terminal:
            raise Conflict("the best episode's trajectory is saved when the session ends; "
                           "export it then")
        raise Conflict("this session has no saved trajectory (it ran no episode, or the "
                       "server stopped before it ended)")
    outputs, inputs = _signal_names(view, trajectory)
    return download(trajectory_csv(trajectory, outputs, inputs), f"{stem}-best-trajectory.csv",
                    "text/csv; charset=utf-8")


@router.get(
    "/{session_id}/export",
    response_class=Response,
    responses={
        200: {"description": "the session document (JSON) or a CSV file, as an attachment",
              "content": {"application/json": {}, "text/csv": {}}},
        **_NOT_FOUND,
        409: {"model": Problem, "description": "no trajectory to export yet"},
    },
)
async def export_session(
    session_id: str,
    request: Request,
    manager: ManagerDep,
    credentials: CredentialsDep,
    identity: IdentityDep,
    format: Annotated[Literal["json", "csv"], Query()] = "json",
    what: Annotated[Literal["episodes", "trajectory"], Query(
        description="csv only: one row per episode, or the best episode's full trajectory")
    ] = "episodes",
) -> Response:
    """Download the session: its document (JSON), its episodes or best trajectory (CSV)."""
    return await run_in_threadpool(_export, manager, credentials, identity, session_id, format,
                                   what, private(request))
