"""``/api/class``: the instructor's view of a class: one row per student, bulk delete, reset, CSV.

Every route here is the instructor's (403 for anyone else). A student is named by the short
label the server derives from the identity (``guest-xxxxxx``, as ``GET /api/me`` reports
it): stable and public, unlike the identity itself, which is the student's cookie.
"""

from __future__ import annotations

import csv
import io
from typing import Any

from fastapi import APIRouter
from starlette.concurrency import run_in_threadpool
from starlette.responses import Response

from pidlab.api.deps import CredentialsDep, IdentityDep, ManagerDep
from pidlab.api.present import iso
from pidlab.api.problems import Forbidden
from pidlab.api.responses import JSONResponse, download
from pidlab.api.routes.sessions import list_items
from pidlab.api.schemas import ClassDeleted, ClassDeleteRequest, ClassStudent, Problem
from pidlab.core.status import SessionStatus
from pidlab.service.identity import Credentials, Identity
from pidlab.service.sessions import SessionManager

router = APIRouter(prefix="/api/class", tags=["class"])

#: The newest sessions listed with each student.
RECENT_PER_STUDENT = 20
#: Sessions read for the class view (the newest first); older ones still count in the totals.
MAX_CLASS_SESSIONS = 5000
_FORBIDDEN: dict[int | str, dict[str, Any]] = {403: {"model": Problem}}


def _instructor(identity: Identity) -> None:
    if not identity.instructor:
        raise Forbidden("this is the instructor's view: sign in with the instructor code "
                        "(POST /api/access with role instructor)")


def students(manager: SessionManager, credentials: Credentials,
             identity: Identity) -> list[dict[str, Any]]:
    """One row per student: everyone with a session or a display name, newest activity first."""
    store = manager.store
    activity = {a.owner: a for a in store.sessions.by_owner()}
    named = {ident: (name, when) for ident, name, when in store.names.everyone()}
    rows = store.sessions.listing(owner=None, limit=MAX_CLASS_SESSIONS)
    items = list_items(manager, credentials, identity, rows)
    by_owner: dict[str, list[dict[str, Any]]] = {}
    for row, item in zip(rows, items, strict=True):
        by_owner.setdefault(row.owner, []).append(item)
    out: list[tuple[float, dict[str, Any]]] = []
    for owner in set(activity) | set(named):
        mine = by_owner.get(owner, [])
        act = activity.get(owner)
        name, named_at = named.get(owner, (None, None))
        # live sessions: their best cost as it is now (the listing's overlay)
        costs = [(i["best_cost"], i["id"]) for i in mine if i["best_cost"] is not None]
        best = min(costs) if costs else None
        if best is None and act is not None and act.best_cost is not None:
            best = (act.best_cost, None)
        times = [t for t in (act.last_activity if act else None, named_at) if t is not None]
        out.append((max(times) if times else 0.0, {
            "student": credentials.label(owner),
            "name": name,
            "sessions": act.sessions if act else 0,
            "active": sum(1 for i in mine if not SessionStatus(i["status"]).terminal),
            "best_cost": best[0] if best else None,
            "best_session": best[1] if best else None,
            "last_activity": iso(max(times)) if times else None,
            "recent": mine[:RECENT_PER_STUDENT],
        }))
    out.sort(key=lambda pair: (-pair[0], pair[1]["student"]))
    return [row for _, row in out]


@router.get("", response_model=list[ClassStudent], responses=_FORBIDDEN)
async def class_view(manager: ManagerDep, credentials: CredentialsDep,
                     identity: IdentityDep) -> Response:
    """One row per student: name, sessions, best cost, last activity, newest sessions."""
    _instructor(identity)
    return JSONResponse(await run_in_threadpool(students, manager, credentials, identity))


def _owners_of(manager: SessionManager, credentials: Credentials, labels: set[str]) -> list[str]:
    """The identities behind student labels (those with sessions or a name)."""
    owners = {a.owner for a in manager.store.sessions.by_owner()}
    owners |= {ident for ident, _, _ in manager.store.names.everyone()}
    return [o for o in owners if credentials.label(o) in labels]


def _delete(manager: SessionManager, ids: list[str]) -> int:
    return sum(1 for sid in dict.fromkeys(ids) if manager.delete(sid))


def _bulk_delete(manager: SessionManager, credentials: Credentials,
                 body: ClassDeleteRequest) -> dict[str, int]:
    owners = _owners_of(manager, credentials, set(body.students)) if body.students else []
    ids = list(body.ids) + manager.store.sessions.ids_of(owners)
    return {"sessions": _delete(manager, ids), "names": 0}


def _reset(manager: SessionManager) -> dict[str, int]:
    deleted = _delete(manager, manager.store.sessions.all_ids())
    return {"sessions": deleted, "names": manager.store.names.clear()}


@router.post("/delete", response_model=ClassDeleted, responses=_FORBIDDEN)
async def delete_many(body: ClassDeleteRequest, manager: ManagerDep,
                      credentials: CredentialsDep, identity: IdentityDep) -> Response:
    """Delete sessions by id and every session of the given students (running ones stop)."""
    _instructor(identity)
    return JSONResponse(await run_in_threadpool(_bulk_delete, manager, credentials, body))


@router.delete("", response_model=ClassDeleted, responses=_FORBIDDEN)
async def reset_class(manager: ManagerDep, identity: IdentityDep) -> Response:
    """Reset the class: delete every session (running ones stop) and forget every name."""
    _instructor(identity)
    return JSONResponse(await run_in_threadpool(_reset, manager))


def class_csv(rows: list[dict[str, Any]]) -> str:
    """One row per student: label, name, sessions, active, best cost and its session, last activity."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["student", "name", "sessions", "active", "best_cost", "best_session",
                     "last_activity"])
    for s in rows:
        best = s["best_cost"]
        writer.writerow([s["student"], s["name"] or "", s["sessions"], s["active"],
                         "" if best is None else repr(float(best)), s["best_session"] or "",
                         s["last_activity"] or ""])
    return out.getvalue()


@router.get("/export", response_class=Response, responses={
    200: {"description": "the class as CSV, one row per student", "content": {"text/csv": {}}},
    **_FORBIDDEN,
})
async def export_class(manager: ManagerDep, credentials: CredentialsDep,
                       identity: IdentityDep) -> Response:
    """The class as a CSV download: one row per student."""
    _instructor(identity)
    rows = await run_in_threadpool(students, manager, credentials, identity)
    return download(class_csv(rows), "pidlab-class.csv", "text/csv; charset=utf-8")
