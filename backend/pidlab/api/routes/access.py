"""``/api/access`` and ``/api/me``: the access code, the instructor credential, display names."""

from __future__ import annotations

import time
import unicodedata

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool
from starlette.responses import Response

from pidlab.api.deps import CredentialsDep, IdentityDep, StoreDep
from pidlab.api.errors import problem
from pidlab.api.middleware import cookie_header
from pidlab.api.responses import JSONResponse
from pidlab.api.schemas import AccessRequest, Me, NameRequest, Problem
from pidlab.service.identity import ACCESS_COOKIE, INSTRUCTOR_COOKIE, Credentials, Identity
from pidlab.service.limits import RateLimiter
from pidlab.service.store import Store

router = APIRouter(prefix="/api", tags=["access"])

ACCESS_MAX_AGE = 30 * 24 * 3600


def failure_limiter() -> RateLimiter:
    """Wrong codes per client address: 10 at once, then one every 6 s (no brute forcing)."""
    return RateLimiter(rate=1 / 6, capacity=10)


def _me(store: Store, credentials: Credentials, identity: Identity) -> dict[str, object]:
    return {
        "label": identity.label,
        "name": store.names.get(identity.id),
        "access_required": credentials.access_required,
        "authorized": identity.authorized,
        "instructor": identity.instructor,
    }


@router.post("/access", status_code=204, response_class=Response,
             responses={401: {"model": Problem}, 429: {"model": Problem}})
async def access(body: AccessRequest, request: Request, credentials: CredentialsDep) -> Response:
    """Trade the access (or instructor) code for an HttpOnly cookie; 401 if it is wrong."""
    client = request.client.host if request.client else "?"
    if body.role == "student" and not credentials.access_required:
        return Response(status_code=204)  # nothing to unlock
    token = credentials.check_code(body.code, body.role)
    if token is None:
        failures: RateLimiter = request.app.state.access_failures
        wait = failures.acquire(client)
        if wait > 0:
            retry = max(1, int(wait + 0.999))
            return problem(429, f"Too many wrong codes; try again in {retry} s.",
                           {"Retry-After": str(retry)})
        what = "instructor code" if body.role == "instructor" else "access code"
        if body.role == "instructor" and not credentials.instructor_enabled:
            return problem(401, "this server has no instructor code configured")
        return problem(401, f"that is not the {what}")
    name = ACCESS_COOKIE if body.role == "student" else INSTRUCTOR_COOKIE
    response = Response(status_code=204)
    response.headers.append("set-cookie", cookie_header(
        name, token, secure=request.url.scheme == "https", max_age=ACCESS_MAX_AGE))
    return response


@router.get("/me", response_model=Me)
async def me(store: StoreDep, credentials: CredentialsDep, identity: IdentityDep) -> Response:
    """Who the server thinks the caller is, and whether an access code is needed."""
    return JSONResponse(await run_in_threadpool(_me, store, credentials, identity))


def clean_name(raw: str | None) -> str | None:
    """A display name without control characters or runs of spaces; empty means none."""
    if raw is None:
        return None
    text = "".join(ch for ch in unicodedata.normalize("NFC", raw)
                   if unicodedata.category(ch)[0] != "C")
    text = " ".join(text.split())
    return text or None


@router.put("/me", response_model=Me, responses={401: {"model": Problem}})
async def set_name(body: NameRequest, store: StoreDep, credentials: CredentialsDep,
                   identity: IdentityDep) -> Response:
    """Set the display name the instructor's view shows (null or empty clears it)."""
    if not identity.authorized:
        return problem(401, "this server needs the access code: send it to POST /api/access")
    await run_in_threadpool(store.names.set, identity.id, clean_name(body.name),
                            now=time.time())
    return JSONResponse(await run_in_threadpool(_me, store, credentials, identity))
