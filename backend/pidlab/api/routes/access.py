"""``/api/access`` and ``/api/me``: the access code, the instructor credential, display names."""

from __future__ import annotations

import re
import time
import unicodedata
from typing import Literal

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool
from starlette.responses import Response

from pidlab.api.deps import CredentialsDep, IdentityDep, StoreDep
from pidlab.api.errors import located
from pidlab.api.middleware import Gate, Refusal, cookie_header, is_https
from pidlab.api.problems import ApiProblem, Conflict, Unauthorized
from pidlab.api.responses import JSONResponse
from pidlab.api.schemas import AccessRequest, Me, NameRequest, Problem
from pidlab.service.identity import (
    ACCESS_COOKIE,
    ID_COOKIE,
    INSTRUCTOR_COOKIE,
    NO_IDENTITY,
    Credentials,
    Identity,
)
from pidlab.service.store import Store

router = APIRouter(prefix="/api", tags=["access"])

#: Names nobody may take (compared by ``name_key``): they would pass for staff, or for
#: another student's automatic label.
RESERVED_NAMES = frozenset({"instructor", "instructor (staff)", "staff", "admin"})
_LABEL_RE = re.compile(r"^guest-[0-9a-f]{6}$")


def _me(store: Store, credentials: Credentials, identity: Identity) -> dict[str, object]:
    known = identity.id != NO_IDENTITY
    return {
        "label": identity.label,
        "name": store.names.get(identity.id) if known else None,
        "access_required": credentials.access_required,
        "authorized": identity.authorized,
        "instructor": identity.instructor,
    }


def _refusal(refusal: Refusal) -> ApiProblem:
    return ApiProblem(refusal.detail, refusal.headers, status=refusal.status)


@router.post("/access", status_code=204, response_class=Response,
             responses={401: {"model": Problem}, 429: {"model": Problem}})
async def access(body: AccessRequest, request: Request, credentials: CredentialsDep,
                 identity: IdentityDep) -> Response:
    """Trade the access (or instructor) code for an HttpOnly cookie; 401 if it is wrong."""
    if body.role == "student" and not credentials.access_required:
        return Response(status_code=204)  # nothing to unlock
    gate: Gate = request.app.state.gate
    ident = identity.id or None
    refusal = gate.guess_refusal(identity.address, ident)
    if refusal is not None:
        raise _refusal(refusal)
    token = credentials.check_code(body.code, body.role)
    if token is None:
        gate.guesses.failed(identity.address, ident)
        if body.role == "instructor" and not credentials.instructor_enabled:
            raise Unauthorized("this server has no instructor code configured")
        what = "instructor code" if body.role == "instructor" else "access code"
        raise Unauthorized(f"that is not the {what}")
    secure = is_https(request.scope)
    response = Response(status_code=204)
    if identity.id == NO_IDENTITY:  # the first request past the code: now an identity
        minted = gate.mint(identity.address)
        if isinstance(minted, Refusal):
            raise _refusal(minted)
        response.headers.append("set-cookie", cookie_header(ID_COOKIE, minted[1], secure=secure))
    name = ACCESS_COOKIE if body.role == "student" else INSTRUCTOR_COOKIE
    response.headers.append("set-cookie", cookie_header(
        name, token, secure=secure, max_age=credentials.max_age[body.role]))
    return response


@router.delete("/access", status_code=204, response_class=Response)
async def sign_out(request: Request, credentials: CredentialsDep,
                   role: Literal["instructor", "student"] = "instructor") -> Response:
    """Sign out: drop the instructor credential (``role=student``: the access code too).

    The cookie's token is revoked on the server, so a copy of it stops working
    as well. The identity (and so the caller's sessions) is kept.
    """
    secure = is_https(request.scope)
    response = Response(status_code=204)
    cookies = request.cookies
    dropped = [INSTRUCTOR_COOKIE] + ([ACCESS_COOKIE] if role == "student" else [])
    for name in dropped:
        credentials.revoke(cookies.get(name), "instructor" if name == INSTRUCTOR_COOKIE
                           else "student")
        response.headers.append("set-cookie", cookie_header(name, "", secure=secure, max_age=0))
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


def name_key(name: str) -> str:
    """What two names must differ in: compatibility forms, case, spacing and format marks.

    ``Ｉｎｓｔｒｕｃｔｏｒ``, ``INSTRUCTOR`` and ``instructor`` are one name.
    """
    text = unicodedata.normalize("NFKC", name).casefold()
    text = "".join(ch for ch in text if unicodedata.category(ch) not in ("Cf", "Mn"))
    return " ".join(text.split())


@router.put("/me", response_model=Me, responses={401: {"model": Problem},
                                                  409: {"model": Problem}})
async def set_name(body: NameRequest, store: StoreDep, credentials: CredentialsDep,
                   identity: IdentityDep) -> Response:
    """Set the display name the instructor's view shows (null or empty clears it)."""
    if not identity.authorized or identity.id == NO_IDENTITY:
        raise Unauthorized("this server needs the access code: send it to POST /api/access")
    name = clean_name(body.name)
    if name is None:
        await run_in_threadpool(store.names.set, identity.id, None, now=time.time())
    else:
        key = name_key(name)
        if key in RESERVED_NAMES or key.endswith("(staff)") or _LABEL_RE.match(key):
            return located([{
                "loc": ["body", "name"], "type": "value_error",
                "msg": f"name: {name!r} is reserved (it would pass for staff or for "
                       "another student's label); choose another",
            }])
        claimed = await run_in_threadpool(store.names.claim, identity.id, name, name_key,
                                          now=time.time())
        if not claimed:
            raise Conflict(f"the name {name!r} is already taken; choose another")
    return JSONResponse(await run_in_threadpool(_me, store, credentials, identity))
