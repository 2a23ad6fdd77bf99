"""Exception handlers: every refusal is a 4xx with a sentence, never a 500 for bad input.

The one module that renders error bodies: ``{"detail": sentence}`` for the
``pidlab.api.problems`` exceptions, limits and quotas, ``{"detail": [...]}`` (422)
for validation, core and non-finite errors.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from starlette.requests import Request
from starlette.responses import Response

from pidlab.api.problems import ApiProblem, retry_after_header
from pidlab.api.responses import JSONResponse
from pidlab.contract.messages import errors_of, request_error
from pidlab.core.errors import PidlabError
from pidlab.encoding import NonFiniteError
from pidlab.service.limits import LimitExceeded
from pidlab.service.store import QuotaExceeded

log = logging.getLogger("pidlab.api")


def problem(status: int, detail: str, headers: dict[str, str] | None = None) -> Response:
    """``{"detail": sentence}`` with a status: the one place such a body is built."""
    return JSONResponse({"detail": detail}, status_code=status, headers=headers)


def located(errors: list[dict[str, Any]]) -> Response:
    """422 ``{"detail": [{loc, msg, type}, ...]}``: the one place such a body is built."""
    return JSONResponse({"detail": errors}, status_code=422)


def pidlab_error_response(exc: PidlabError) -> Response:
    """A core or contract refusal located in the body."""
    return located(errors_of(exc, ("body",)))


async def _validation(request: Request, exc: Exception) -> Response:
    errors = exc.errors() if isinstance(exc, RequestValidationError) else []
    return located([request_error(e) for e in errors])


async def _pidlab(request: Request, exc: Exception) -> Response:
    if not isinstance(exc, PidlabError):  # registered for PidlabError only
        raise exc
    return pidlab_error_response(exc)


async def _limit(request: Request, exc: Exception) -> Response:
    if not isinstance(exc, LimitExceeded):  # registered for LimitExceeded only
        raise exc
    return problem(429, exc.message, retry_after_header(exc.retry_after))


async def _quota(request: Request, exc: Exception) -> Response:
    if not isinstance(exc, QuotaExceeded):  # registered for QuotaExceeded only
        raise exc
    return problem(exc.status, exc.message)


async def _non_finite(request: Request, exc: Exception) -> Response:
    log.warning("a result held a non-finite number: %s (%s %s)", exc, request.method,
                request.url.path)
    return located([{
        "loc": ["body"],
        "msg": "the computation produced a number too large to represent (the system blows "
               "up); use smaller values",
        "type": "value_error",
    }])


async def _api_problem(request: Request, exc: Exception) -> Response:
    if not isinstance(exc, ApiProblem):  # registered for ApiProblem only
        raise exc
    return problem(exc.status, exc.detail, exc.headers or None)


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(ApiProblem, _api_problem)
    app.add_exception_handler(PidlabError, _pidlab)
    app.add_exception_handler(LimitExceeded, _limit)
    app.add_exception_handler(QuotaExceeded, _quota)
    app.add_exception_handler(NonFiniteError, _non_finite)
