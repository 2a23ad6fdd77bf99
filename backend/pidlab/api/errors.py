"""Exception handlers: every refusal is a 4xx with a sentence, never a 500 for bad input."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from starlette.requests import Request
from starlette.responses import Response

from pidlab.api.responses import JSONResponse
from pidlab.api.schemas import UNION_TAGS
from pidlab.core.errors import PidlabError
from pidlab.encoding import NonFiniteError
from pidlab.service.limits import LimitExceeded
from pidlab.service.store import QuotaExceeded

log = logging.getLogger("pidlab.api")

_FRIENDLY = {
    "missing": "is required",
    "extra_forbidden": "is not a field of this object; check its spelling",
}


def _path(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def clean_error(err: dict[str, Any]) -> dict[str, Any]:
    """One validation error as the API shows it: ``loc``, ``msg``, ``type``, no echo of input.

    The submitted value is left out (it may be NaN, which JSON cannot carry, or
    large); union tags are taken out of the location; the message names the field.
    """
    loc = tuple(p for p in err.get("loc", ()) if p not in UNION_TAGS)
    kind = str(err.get("type", "value_error"))
    msg = str(err.get("msg", "is not valid"))
    if kind == "json_invalid":
        detail = (err.get("ctx") or {}).get("error")
        msg = f"the request body is not valid JSON: {detail}" if detail else msg
        loc = ("body",)
    elif loc == ("body",) and kind in ("model_attributes_type", "dict_type", "missing"):
        msg = "the body must be a JSON object, sent with Content-Type: application/json"
    else:
        msg = _FRIENDLY.get(kind, msg)
    field = _path(loc[1:]) if loc and loc[0] in ("body", "query", "path") else _path(loc)
    if field:
        msg = f"{field}: {msg}"
    return {"loc": list(loc), "msg": msg, "type": kind}


def problem(status: int, detail: str, headers: dict[str, str] | None = None) -> Response:
    """``{"detail": sentence}`` with a status."""
    return JSONResponse({"detail": detail}, status_code=status, headers=headers)


def pidlab_error_response(exc: PidlabError) -> Response:
    """A core refusal located in the body."""
    loc = ["body", *exc.loc]
    field = _path(tuple(exc.loc))
    named = any(isinstance(part, str) and part in exc.msg for part in exc.loc)
    msg = exc.msg if not field or named else f"{field}: {exc.msg}"
    return JSONResponse(
        {"detail": [{"loc": loc, "msg": msg, "type": "value_error"}]}, status_code=422
    )


async def _validation(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, RequestValidationError)
    return JSONResponse({"detail": [clean_error(e) for e in exc.errors()]}, status_code=422)


async def _pidlab(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, PidlabError)
    return pidlab_error_response(exc)


async def _limit(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, LimitExceeded)
    return problem(429, exc.message, {"Retry-After": str(exc.retry_after)})


async def _quota(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, QuotaExceeded)
    return problem(exc.status, exc.message)


async def _non_finite(request: Request, exc: Exception) -> Response:
    log.warning("a result held a non-finite number: %s (%s %s)", exc, request.method,
                request.url.path)
    return JSONResponse({"detail": [{
        "loc": ["body"],
        "msg": "the computation produced a number too large to represent (the system blows "
               "up); use smaller values",
        "type": "value_error",
    }]}, status_code=422)


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(PidlabError, _pidlab)
    app.add_exception_handler(LimitExceeded, _limit)
    app.add_exception_handler(QuotaExceeded, _quota)
    app.add_exception_handler(NonFiniteError, _non_finite)
